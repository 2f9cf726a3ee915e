"""Adaptive antialiasing (``--adaptive``): the pixel centres first, then the --spp
stratified samples only where a pixel's centre differs from a neighbour's. Each
pixel is then exactly the uniform render's (refined) or the 1-sample render's
(not refined); the AOVs and outlines are the uniform render's; and the beauty is
within ``celhair diff``'s CI tolerance (0.004 on at most 0.5 % of the pixels) of
the uniform render's, from far fewer samples."""

from __future__ import annotations

import numpy as np
import pytest

from celhair.fileio import open_stage
from celhair.render.renderer import RenderOptions, render_frame
from celhair.render.scene import read_scene

RESOLUTION = (320, 180)


@pytest.mark.parametrize("example", ["side-tail", "split-merge"])
def test_adaptive_matches_uniform_sampling_from_fewer_samples(examples_dir, example):
    stage = open_stage(examples_dir / example / "shot.usda")
    scene = read_scene(stage, 13.0, file=example, resolution=RESOLUTION)
    one = render_frame(scene, RenderOptions(spp=1, seed=3))
    uniform = render_frame(scene, RenderOptions(spp=4, seed=3))
    adaptive = render_frame(scene, RenderOptions(spp=4, seed=3, adaptive=True))
    as_uniform = np.all(adaptive.beauty == uniform.beauty, axis=-1)
    as_one = np.all(adaptive.beauty == one.beauty, axis=-1)
    assert np.all(as_uniform | as_one)
    assert (as_uniform & ~as_one).sum() > 50  # edges were refined
    for aov in ("ids", "depth", "normal", "intensity", "material", "outline"):
        np.testing.assert_array_equal(getattr(adaptive, aov), getattr(uniform, aov))
    off = np.abs(adaptive.beauty - uniform.beauty).max(axis=-1) > 0.004
    assert off.sum() <= 0.005 * off.size, off.sum()
    # 1 spp alone is visibly worse than that, and adaptive traced far fewer samples
    assert (np.abs(one.beauty - uniform.beauty).max(axis=-1) > 0.004).sum() > 2 * off.sum()
    assert adaptive.stats["samples"] < 0.5 * uniform.stats["samples"]
    assert 0 < adaptive.stats["refined_pixels"] < 0.25 * off.size


def test_adaptive_with_one_sample_is_the_one_sample_render(examples_dir):
    stage = open_stage(examples_dir / "side-tail" / "shot.usda")
    scene = read_scene(stage, 13.0, file="side-tail", resolution=(96, 54))
    one = render_frame(scene, RenderOptions(spp=1))
    adaptive = render_frame(scene, RenderOptions(spp=1, adaptive=True))
    np.testing.assert_array_equal(adaptive.beauty, one.beauty)
    assert adaptive.stats["refined_pixels"] == 0
