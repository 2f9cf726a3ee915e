"""PinholeCamera.crop: a window of a frame rendered on its own is that window of the
frame, pixel for pixel (the benchmark times paper mode on such windows at the full
frame's pixel density; a farm could split a frame the same way)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from celhair.fileio import open_stage
from celhair.render.renderer import RenderOptions, build_layers, build_surfaces, render_frame
from celhair.render.scene import read_scene
from tests.render.stages import straight, write_stage

RESOLUTION = (96, 64)
OPTIONS = RenderOptions(outlines=False, cryptomatte=False, clean_shade=False, threads=2)


def render(scene):
    return render_frame(
        scene, OPTIONS, layers=build_layers(scene, "lipschitz"), surfaces=build_surfaces(scene)
    )


@pytest.mark.parametrize("window", [(20, 10, 40, 30), (0, 33, 96, 31), (57, 0, 39, 64)])
def test_a_cropped_camera_renders_that_window_of_the_frame(tmp_path, window):
    # Three wisps, two merging, across the view: silhouettes, a blend and the background.
    curves = [straight(z, r, 1.0) for z, r in ((-0.012, 0.006), (0.0, 0.005), (0.006, 0.004))]
    path = write_stage(tmp_path / "wisps.usda", curves, 0.5, resolution=RESOLUTION)
    scene = read_scene(open_stage(path), 1.0, file=str(path), resolution=RESOLUTION)
    frame = render(scene)
    x0, y0, w, h = window
    crop = render(
        dataclasses.replace(scene, width=w, height=h, camera=scene.camera.crop(x0, y0, w, h, *RESOLUTION))
    )

    ids = frame.ids[y0 : y0 + h, x0 : x0 + w]
    assert (ids > 0).any() and (ids == 0).any()  # the window holds hair and background
    assert np.array_equal(crop.ids, ids)
    hit = ids > 0
    depth = frame.depth[y0 : y0 + h, x0 : x0 + w]
    np.testing.assert_allclose(crop.depth[hit], depth[hit], rtol=1e-5)
    normal = frame.normal[y0 : y0 + h, x0 : x0 + w]
    np.testing.assert_allclose(crop.normal[hit], normal[hit], atol=1e-4)
