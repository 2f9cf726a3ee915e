"""Analytic checks of the marched surface: an isolated straight skeleton is a tube
of the iso radius r * x where f_density(x) * w = threshold (eqs. 9-10), and two
skeletons are two tubes far apart and one surface close together (figure 5)."""

from __future__ import annotations

import numpy as np
import pytest

from celhair.fileio import open_stage
from celhair.render.renderer import RenderOptions, march_settings, render_frame
from celhair.render.scene import read_scene
from tests.render.stages import CAMERA_DISTANCE, pixel_half_width, straight, write_stage


def iso_fraction(weight: float, threshold: float) -> float:
    """Solve the piecewise quadratic f_density(x) * w = T for x in closed form."""
    q = threshold / weight
    return np.sqrt((1.0 - q) / 3.0) if q >= 2.0 / 3.0 else 1.0 - np.sqrt(2.0 * q / 3.0)


def runs(column: np.ndarray) -> list[tuple[int, int]]:
    """(start, length) of each run of True."""
    padded = np.concatenate([[False], column, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b - a)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


@pytest.mark.parametrize("mode", ["lipschitz", "paper"])
@pytest.mark.parametrize(
    ("radius", "weight", "threshold"), [(0.02, 1.0, 0.35), (0.015, 1.5, 0.5), (0.025, 1.0, 0.8)]
)
def test_tube_width_matches_iso_radius(tmp_path, mode, radius, weight, threshold):
    path = write_stage(
        tmp_path / "tube.usda", [straight(0.0, radius, weight)], threshold, resolution=(48, 96)
    )
    scene = read_scene(open_stage(path), 1.0, file=str(path))
    frame = render_frame(scene, RenderOptions(mode=mode, outlines=False))
    column = frame.alpha[:, 24] > 0.5
    ((start, length),) = runs(column)
    expected = 2.0 * pixel_half_width(radius * iso_fraction(weight, threshold), 96)
    assert abs(length - expected) <= 1.0, (length, expected)
    # centred on the image row of the skeleton
    assert abs(start + length / 2.0 - 48.0) <= 1.0


def test_figure5_two_tubes_far_apart_one_surface_close(tmp_path):
    r, w, t = 0.02, 1.0, 0.35
    far = write_stage(
        tmp_path / "far.usda", [straight(-1.1 * r, r, w), straight(1.1 * r, r, w)], t, resolution=(48, 96)
    )
    near = write_stage(
        tmp_path / "near.usda", [straight(-0.25 * r, r, w), straight(0.25 * r, r, w)], t, resolution=(48, 96)
    )
    far_frame = render_frame(read_scene(open_stage(far), 1.0, file=str(far)), RenderOptions(outlines=False))
    near_frame = render_frame(
        read_scene(open_stage(near), 1.0, file=str(near)), RenderOptions(outlines=False)
    )
    far_runs = runs(far_frame.alpha[:, 24] > 0.5)
    near_runs = runs(near_frame.alpha[:, 24] > 0.5)
    assert len(far_runs) == 2, far_runs
    assert len(near_runs) == 1, near_runs
    # Far apart each tube keeps the isolated iso radius.
    expected = 2.0 * pixel_half_width(r * iso_fraction(w, t), 96)
    for _, length in far_runs:
        assert abs(length - expected) <= 1.0
    # Close together the surface reaches at least one iso radius beyond each skeleton.
    offset_px = pixel_half_width(0.5 * r, 96)  # the two skeletons span 0.5 r
    assert near_runs[0][1] >= expected + offset_px - 1.0
    # Both curves are in the id AOV of the merged surface (the dominant curve changes).
    assert set(np.unique(near_frame.ids[near_frame.ids > 0])) == {1, 2}


def test_tube_hits_within_tolerance_with_exact_normals(tmp_path):
    """Away from its ends the field of a straight skeleton of constant radius and
    weight depends on the distance to it alone: the iso surface is a cylinder of the
    iso radius, and the field's gradient is radial everywhere. So each hit lies
    within the march's hit tolerance (``tolerance`` x its distance) of that
    cylinder, and its normal is the radial direction at the hit itself, whether the
    hit is a point the march evaluated or one it refined to."""
    r, w, threshold = 0.02, 1.0, 0.35
    path = write_stage(tmp_path / "tube.usda", [straight(0.0, r, w)], threshold, resolution=(96, 96))
    scene = read_scene(open_stage(path), 1.0, file=str(path))
    frame = render_frame(scene, RenderOptions(outlines=False))
    middle = np.s_[:, 24:72]  # well inside the skeleton's ends (x within +-0.15 of +-0.3)
    hit = frame.alpha[middle] > 0.5
    position, normal = frame.position[middle][hit], frame.normal[middle][hit]
    assert len(position) > 1000
    rho = np.hypot(position[:, 1], position[:, 2])
    distance = np.linalg.norm(position - np.array([0.0, -CAMERA_DISTANCE, 0.0]), axis=1)
    tolerance = march_settings(scene, "lipschitz").tolerance * distance
    iso = r * iso_fraction(w, threshold)
    assert np.all(np.abs(rho - iso) <= 1.001 * tolerance), float(np.max(np.abs(rho - iso) / tolerance))
    radial = np.stack([np.zeros(len(rho)), position[:, 1] / rho, position[:, 2] / rho], axis=1)
    np.testing.assert_allclose(normal, radial, atol=1e-5)
