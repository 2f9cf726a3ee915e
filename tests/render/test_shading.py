"""The toon shading is exactly eqs. 18-26: recomputed in numpy from the N AOV in
the head-local frame, it matches the I_* AOVs and the beauty."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf

from celhair.examples.stage import sway
from celhair.fileio import open_stage
from celhair.render.colour import ColourPipeline
from celhair.render.renderer import RenderOptions, core_materials, render_frame
from celhair.render.scene import read_scene


def toon_numpy(normal: np.ndarray, light: np.ndarray, frame: np.ndarray) -> dict[str, np.ndarray]:
    """Eqs. 18-23 for unit normals (..., 3), one unit light direction, head axes rows E_x, E_y, E_z."""
    ex, ey, ez = frame
    nx, ny, nz = normal @ ex, normal @ ey, normal @ ez
    lx, ly, lz = light @ ex, light @ ey, light @ ez
    n_lat, l_lat = nz, lz  # (19)
    n_long, l_long = np.hypot(nx, ny), np.hypot(lx, ly)  # (20)
    specular = n_lat * l_lat + n_long * l_long  # (18)
    latitude = 0.5 * (n_lat + 1.0)  # (22)
    with np.errstate(invalid="ignore", divide="ignore"):
        horizontal = np.where(n_long > 0, (lx / l_long) * (nx / n_long) + (ly / l_long) * (ny / n_long), 0.0)
    longitude = 0.5 * (horizontal + 1.0)  # (23)
    return dict(
        specular=specular, diffuse=latitude * longitude, latitude=latitude, longitude=longitude
    )  # (21)


@pytest.mark.parametrize("time", [1.0, 7.0])
def test_eqs_18_to_26_recomputed_from_normals(examples_dir, time):
    stage = open_stage(examples_dir / "side-tail" / "shot.usda")
    scene = read_scene(stage, time, file="side-tail", resolution=(240, 135))
    # The head frame is the head Xform's rotation at this time code.
    _, rotate = sway(time)
    rotation = np.array(
        Gf.Matrix4d().SetRotate(
            Gf.Rotation(Gf.Vec3d(1, 0, 0), rotate[0])
            * Gf.Rotation(Gf.Vec3d(0, 1, 0), rotate[1])
            * Gf.Rotation(Gf.Vec3d(0, 0, 1), rotate[2])
        )
    )[:3, :3]
    np.testing.assert_allclose(scene.head, rotation, atol=1e-6)
    assert len(scene.lights) == 1

    colour = ColourPipeline()
    # The paper's equations exactly: without the shade-speck cleanup (shade_regions.py).
    frame = render_frame(scene, RenderOptions(outlines=False, clean_shade=False), colour)
    covered = frame.ids > 0
    assert covered.sum() > 1000
    n = frame.normal[covered].astype(np.float64)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)
    ref = toon_numpy(n, scene.lights[0].astype(np.float64), scene.head.astype(np.float64))
    for k, name in enumerate(("specular", "diffuse", "latitude", "longitude")):
        np.testing.assert_allclose(frame.intensity[covered][:, k], ref[name], atol=2e-5, err_msg=name)

    # eqs. 24-26: thresholds to colours, summed.
    materials = core_materials(scene, colour)
    table = np.array(
        [[t.t_specular, t.t_diffuse, *t.c_specular, *t.c_diffuse, *t.c_shade] for t in materials], np.float32
    )
    m = frame.material[covered]
    t_spec, t_diff = table[m, 0], table[m, 1]
    c_spec, c_diff, c_shade = table[m, 2:5], table[m, 5:8], table[m, 8:11]
    expected = np.where((ref["specular"] > t_spec)[:, None], c_spec, 0.0) + np.where(
        (ref["diffuse"] > t_diff)[:, None], c_diff, c_shade
    )
    clear = (np.abs(ref["specular"] - t_spec) > 1e-4) & (np.abs(ref["diffuse"] - t_diff) > 1e-4)
    assert clear.mean() > 0.95
    np.testing.assert_allclose(frame.beauty[covered][clear, :3], expected[clear], atol=1e-6)
    np.testing.assert_allclose(frame.beauty[covered][:, 3], 1.0)
    # Both tones appear on the hair (the shading is not flat).
    hair = covered & (frame.ids <= scene.hair_curve_count)
    lit = frame.intensity[hair][:, 1] > table[frame.material[hair], 1]
    assert 0.02 < lit.mean() < 0.98


def test_head_sphere_shades_with_smooth_normals(examples_dir):
    stage = open_stage(examples_dir / "side-tail" / "shot.usda")
    scene = read_scene(stage, 1.0, file="side-tail", resolution=(240, 135))
    frame = render_frame(scene, RenderOptions(outlines=False))
    skull_id = next(first for first, _, prim in scene.ids if prim.endswith("/Skull"))
    on = frame.ids == skull_id
    assert on.sum() > 500
    centre = np.array(sway(1.0)[0])
    radial = frame.position[on] - centre
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    np.testing.assert_allclose(frame.normal[on], radial, atol=5e-3)
