"""Golden images of both examples (beauty RGBA, 160x90, 4 samples per pixel,
outlines on, frame 13), compared with OpenImageIO within the tolerances in
``baseline/tolerances.json``. A failure writes ``<name>_img.exr`` (this render),
``<name>_ref.exr`` (the baseline) and ``<name>_diff.exr`` (|img - ref|) beside
the baselines.

Regenerate the baselines (after an intended change of the look) with::

    CELHAIR_REGENERATE_BASELINES=1 .venv/bin/python -m pytest tests/render/test_golden.py
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from celhair.fileio import open_stage
from celhair.render.diff import compare_images
from celhair.render.image import write_exr
from celhair.render.renderer import RenderOptions, render_frame
from celhair.render.scene import read_scene

BASELINE = Path(__file__).resolve().parent / "baseline"
TOLERANCES = json.loads((BASELINE / "tolerances.json").read_text())
REGENERATE = os.environ.get("CELHAIR_REGENERATE_BASELINES") == "1"


@pytest.mark.parametrize("example", ["side-tail", "split-merge"])
def test_golden_image(examples_dir, tmp_path, example):
    stage = open_stage(examples_dir / example / "shot.usda")
    scene = read_scene(stage, 13.0, file=example, resolution=(160, 90))
    frame = render_frame(scene, RenderOptions(spp=4, seed=7))
    assert frame.alpha.max() == 1.0
    ref = BASELINE / f"{example}.exr"
    if REGENERATE:
        write_exr(frame, ref, {"celhair:baseline": example}, aovs=())
        pytest.skip(f"regenerated {ref}")
    img = tmp_path / f"{example}_img.exr"
    write_exr(frame, img, {}, aovs=())
    tol = TOLERANCES[example]
    result = compare_images(img, ref, fail=tol["fail"], failpercent=tol["failpercent"])
    if not result.passed:
        shutil.copy(img, BASELINE / f"{example}_img.exr")
        shutil.copy(ref, BASELINE / f"{example}_ref.exr")
        compare_images(img, ref, fail=tol["fail"], diff_image=BASELINE / f"{example}_diff.exr")
    assert result.passed, f"{example}: {result.summary()} (see {BASELINE}/{example}_img/_ref/_diff.exr)"
