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

.PHONY: all demo test bench build blender embree clang-format schema lint clean help

all: test

help:
	@echo "make demo    write the example stages to $(OUT)/, simulate the character, render it, validate everything"
	@echo "make test    run the test suite"
	@echo "make bench   run the benchmarks, writing benchmarks/results/*.json"
	@echo "make schema  regenerate schemas/generatedSchema.usda and plugInfo.json"
	@echo "make lint    ruff check, ruff format --check and clang-format --dry-run on the C++ (make test runs it first)"

embree:
	@if ! dpkg -s libembree-dev >/dev/null 2>&1; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "installing libembree-dev (Embree 3) with apt-get"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libembree-dev >/dev/null; \
	  else \
	    echo "celhair needs Embree 3; run: sudo apt-get install libembree-dev"; exit 1; \
	  fi; \
	fi

clang-format:
	@if ! command -v clang-format >/dev/null 2>&1; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "installing clang-format with apt-get"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq clang-format >/dev/null; \
	  else \
	    echo "celhair's lint checks the C++ with clang-format; run: sudo apt-get install clang-format"; exit 1; \
	  fi; \
	fi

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

test: lint blender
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
