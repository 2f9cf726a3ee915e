# celhair: `make demo` runs the main job, `make test` the tests. Each sets up what it
# needs (Debian's libembree-dev, a .venv in the checkout, an editable install) and is
# quick when that is already done.

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
CELHAIR := $(VENV)/bin/celhair
OUT := out
# The editable install is redone when the build inputs change; C++ edits rebuild
# incrementally in build/<wheel tag>.
BUILD_INPUTS := pyproject.toml CMakeLists.txt $(shell find celhair procedurals render sim tracking -name '*.cpp' -o -name '*.hpp' 2>/dev/null)
STAMP := $(VENV)/.celhair-installed
# Blender's Python module for the test that imports cooked meshes into Blender: a
# venv of its own (bpy pins its own numpy and must match Python 3.11 exactly).
BPY_VERSION := 4.2.0
BLENDER_VENV := .venv-blender
BLENDER_STAMP := $(BLENDER_VENV)/.bpy-$(BPY_VERSION)

# C++ sources checked by clang-format (the committed .clang-format; Debian's clang-format 14).
CXX_SOURCES = $(shell git ls-files '*.cpp' '*.hpp' 2>/dev/null)

.PHONY: all demo test bench build blender embree clang-format editor-deps editor-screenshot schema lint clean help

all: test

help:
	@echo "make demo    write the example stages to $(OUT)/, simulate the character, render it, validate everything"
	@echo "make test    run the test suite"
	@echo "make bench   run the benchmarks, writing benchmarks/results/*.json"
	@echo "make schema  regenerate schemas/generatedSchema.usda and plugInfo.json"
	@echo "make lint    ruff check, ruff format --check and clang-format --dry-run on the C++ (make test runs it first)"
	@echo "make editor-screenshot  the README's picture of celhair edit, under Xvfb"

# $(call apt_require,PACKAGES,WHAT): install the Debian packages that are missing (as root), else
# print the exact apt-get line and fail. No commas in WHAT.
define apt_require
	@missing=$$(for p in $(1); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "installing $(2) with apt-get:" $$missing; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	  else \
	    echo "celhair needs $(2); run: sudo apt-get install" $$missing; exit 1; \
	  fi; \
	fi
endef

embree:
	$(call apt_require,libembree-dev,Embree 3)

clang-format:
	$(call apt_require,clang-format,clang-format for the lint of the C++)

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(BUILD_INPUTS) | $(PY) embree
	$(PY) -m pip install -q --disable-pip-version-check scikit-build-core nanobind
	flock build.lock $(PY) -m pip install -q --disable-pip-version-check --no-build-isolation -e '.[dev,farm,opencue]'
	@touch $(STAMP)

build: embree $(STAMP)

$(BLENDER_STAMP):
	$(PYTHON) -m venv $(BLENDER_VENV)
	$(BLENDER_VENV)/bin/python -m pip install -q --disable-pip-version-check bpy==$(BPY_VERSION)
	@touch $(BLENDER_STAMP)

blender: $(BLENDER_STAMP)

# The demo renders every 4th frame of the character's 2 s shot (13 frames at 1280x720,
# 4 samples per pixel): a few minutes on 2 cores.
DEMO_FRAMES := 1-49x4

demo: build
	$(CELHAIR) example character -o $(OUT)/character
	$(CELHAIR) example side-tail -o $(OUT)/side-tail
	$(CELHAIR) example split-merge -o $(OUT)/split-merge
	$(CELHAIR) sim $(OUT)/character/shot.usda --frames 1-49 -o $(OUT)/character/sim.usdc
	$(CELHAIR) validate $(OUT)/character/groom.usda $(OUT)/character/shot.usda \
	  $(OUT)/character/sim.usdc $(OUT)/character/sim.shot.usda \
	  $(OUT)/side-tail/groom.usda $(OUT)/side-tail/shot.usda \
	  $(OUT)/split-merge/groom.usda $(OUT)/split-merge/shot.usda
	$(CELHAIR) info $(OUT)/character/sim.shot.usda
	$(CELHAIR) render $(OUT)/character/sim.shot.usda -o $(OUT)/render/character.####.exr \
	  --frames $(DEMO_FRAMES) --res 1280x720 --spp 4 --png --overwrite
	$(PY) -m celhair.render.preview $(OUT)/render/character.00*.png -o $(OUT)/render/character.gif \
	  --width 480 --fps 6
	@echo "demo: the character's shot simulated ($(OUT)/character/sim.usdc), frames $(DEMO_FRAMES) rendered"
	@echo "      to $(OUT)/render/character.####.exr and .png, preview $(OUT)/render/character.gif"

# The editor's window and its tests: Qt's system libraries, an X server and libfreenect (Kinect) from Debian, and
# PySide6 / pytest-qt / pytest-xvfb (the `editor` extra) in the venv.
EDITOR_APT := libegl1 libgl1 libgl1-mesa-dri libx11-6 libdbus-1-3 libfontconfig1 libfreetype6 \
  libglib2.0-0 libxkbcommon0 fonts-dejavu-core xvfb xauth libxcb-cursor0 libxcb-icccm4 \
  libxcb-keysyms1 libxcb-image0 libxcb-render-util0 libxcb-shape0 libxkbcommon-x11-0 libfreenect0.5
EDITOR_STAMP := $(VENV)/.celhair-editor-installed

editor-deps: build $(EDITOR_STAMP)

$(EDITOR_STAMP): pyproject.toml | $(PY)
	$(call apt_require,$(EDITOR_APT),Qt's libraries and Xvfb for the editor)
	$(PY) -m pip install -q --disable-pip-version-check 'PySide6-Essentials>=6.6' 'pytest-qt>=4.4' 'pytest-xvfb>=3.0'
	@touch $(EDITOR_STAMP)

# The README's picture of the editor: the side tail under Xvfb, committed as editor/images/editor.png.
editor-screenshot: editor-deps
	$(CELHAIR) example side-tail -o $(OUT)/side-tail
	xvfb-run -a $(CELHAIR) edit $(OUT)/side-tail/shot.usda --size 640x360 --screenshot editor/images/editor.png

test: lint blender editor-deps
	$(PY) -m pytest -q

bench: build
	$(PY) -m benchmarks

schema: build
	$(PY) -m celhair.schemas.generate

lint: build clang-format
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	clang-format --dry-run --Werror $(CXX_SOURCES)

clean:
	rm -rf build $(OUT) $(VENV) $(BLENDER_VENV) benchmarks/results
