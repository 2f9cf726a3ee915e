"""Fingertip detection (section 9.1) on synthetic frames with known answers, and the
C++ kernel against the numpy reference."""

from __future__ import annotations

import numpy as np
import pytest

from celhair.tracking.depth_frame import DepthFrame, Intrinsics
from celhair.tracking.fingertips import REJECTED_LABEL, FingertipParams, detect_fingertips, focal_length
from celhair.tracking.fingertips_reference import fingertip_regions_numpy
from celhair.tracking.synthetic_source import SR305_LIKE, SyntheticScene, render_depth

K = SR305_LIKE


def _frame(depth: np.ndarray, k: Intrinsics = K) -> DepthFrame:
    return DepthFrame(depth, 0.0, k)


def _reference(depth, params, k=K):
    return fingertip_regions_numpy(depth, params, focal_length(k))


@pytest.mark.parametrize("seed", range(6))
def test_synthetic_tips_within_a_pixel_and_radius_within_2mm(seed):
    rng = np.random.default_rng(seed)
    mid = np.array([rng.uniform(-0.12, 0.12), rng.uniform(-0.08, 0.08), rng.uniform(0.45, 0.9)])
    half = rng.uniform(0.015, 0.03)
    angle = rng.uniform(0, np.pi)
    offset = half * np.array([np.cos(angle), np.sin(angle), 0.0])
    tips = [mid - offset, mid + offset + np.array([0, 0, rng.uniform(-0.004, 0.004)])]
    r = 0.008
    depth = render_depth(SyntheticScene(tips, finger_radius=r), K)
    det = detect_fingertips(_frame(depth))
    assert det.both_seen
    # The expected pixel of each fingertip: the projection of its sphere's centre
    # (the disc the region covers); nearest point of the tip = centre - r along z.
    expected_px = K.project(np.array(tips))
    found_px = np.array([t.pixel for t in det.tips])
    order = np.argsort([np.linalg.norm(found_px[0] - e) for e in expected_px])
    for tip, e in zip(det.tips, expected_px[order], strict=True):
        assert np.linalg.norm(tip.pixel - e) < 1.0
    apex = np.array(tips) - np.array([0, 0, r])
    true_radius = 0.5 * np.linalg.norm(apex[0] - apex[1])
    found_radius = 0.5 * np.linalg.norm(det.tips[0].position - det.tips[1].position)
    assert abs(found_radius - true_radius) < 0.002
    # The first region is the nearer tip's (step 1: the nearest pixel seeds it).
    nearer = int(np.argmin([t[2] for t in tips]))
    assert np.linalg.norm(det.tips[0].pixel - expected_px[nearer]) < 1.0


def test_threshold_rule_stops_on_a_receding_slope():
    # A plane receding to the right: depth = 0.6 + 0.0005 * u. With threshold 1 cm
    # the region holds exactly the columns within 1 cm of the nearest column.
    h, w = 120, 160
    k = Intrinsics(w, h, 200.0, 200.0, w / 2, h / 2)
    u = np.arange(w, dtype=np.float32)
    depth = np.tile(np.float32(0.6) + np.float32(0.0005) * u, (h, 1))
    params = FingertipParams.paper(threshold=0.01)
    det = detect_fingertips(_frame(depth, k), params)
    region = det.labels == 1
    limit = depth[0, 0] + np.float32(0.01)
    expected_columns = int((depth[0] <= limit).sum())
    assert region.all(axis=0)[:expected_columns].all()
    assert not region[:, expected_columns:].any()
    assert det.tips[0].pixel[0] == pytest.approx((expected_columns - 1) / 2)


def test_nearer_outer_pixel_stops_growth_between_two_bumps():
    # Two bumps 12 mm and 10 mm proud of a plane; the valley between them lies about
    # 11 mm behind the first top, within the 20 mm threshold, so only the "outer pixel
    # nearer than the inner" rule keeps the first region off the second bump.
    h, w = 100, 200
    k = Intrinsics(w, h, 300.0, 300.0, w / 2, h / 2)
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    bump = lambda cu, height: height * np.exp(-((uu - cu) ** 2 + (vv - 50) ** 2) / (2 * 12.0**2))  # noqa: E731
    depth = (0.7 - bump(70, 0.012) - bump(130, 0.010)).astype(np.float32)
    params = FingertipParams.paper(threshold=0.02)
    det = detect_fingertips(_frame(depth, k), params)
    assert len(det.tips) == 2
    assert abs(det.tips[0].seed[0] - 70) <= 1 and abs(det.tips[1].seed[0] - 130) <= 1
    first = det.labels == 1
    # the valley's deepest column is about u = 102; region 1 must stop there
    assert first[:, :100].any() and not first[:, 106:].any()
    # with the rule switched off (a huge tolerance) region 1 would swallow the second bump
    loose_params = FingertipParams(
        threshold=0.02, rise_tolerance=1.0, min_pixels=1, min_depth=0, max_depth=0, max_extent=0, border=0
    )
    loose = detect_fingertips(_frame(depth, k), loose_params)
    assert (loose.labels == 1)[:, 130].any()


def test_holes_are_neither_seeds_nor_region():
    depth = render_depth(SyntheticScene([np.array([-0.02, 0.0, 0.6]), np.array([0.02, 0.0, 0.61])]), K)
    rng = np.random.default_rng(3)
    holed = depth.copy()
    holed[rng.random(depth.shape) < 0.05] = 0.0
    holed[rng.random(depth.shape) < 0.02] = np.nan
    clean = detect_fingertips(_frame(depth))
    det = detect_fingertips(_frame(holed))
    assert det.both_seen
    region = (det.labels == 1) | (det.labels == 2)
    assert not region[(holed == 0) | np.isnan(holed)].any()
    for a, b in zip(clean.tips, det.tips, strict=True):
        assert np.linalg.norm(a.pixel - b.pixel) < 1.0


def test_second_region_excludes_the_first_and_speckle_is_skipped():
    depth = render_depth(SyntheticScene([np.array([-0.03, 0.0, 0.6]), np.array([0.03, 0.0, 0.62])]), K)
    depth[100, 100] = 0.3  # a flying pixel nearer than everything
    det = detect_fingertips(_frame(depth))
    assert det.both_seen
    assert det.labels[100, 100] == REJECTED_LABEL
    assert not ((det.labels == 1) & (det.labels == 2)).any()
    paper = detect_fingertips(_frame(depth), FingertipParams.paper())
    assert paper.tips[0].pixels == 1 and tuple(paper.tips[0].seed) == (100, 100)


def test_wide_and_border_regions_are_rejected():
    wall = np.full((K.height, K.width), 0.9, dtype=np.float32)
    assert detect_fingertips(_frame(wall)).tips == []  # a wall is no fingertip
    depth = render_depth(SyntheticScene([np.array([0.0, 0.0, 0.6]), np.array([0.04, 0.0, 0.6])]), K)
    depth[:, :8] = 0.4  # something near at the image edge
    det = detect_fingertips(_frame(depth))
    assert det.both_seen and all(t.pixel[0] > 100 for t in det.tips)


@pytest.mark.parametrize("case", ["synthetic", "noisy", "paper"])
def test_kernel_matches_numpy_reference(case):
    tips = [np.array([-0.025, 0.01, 0.55]), np.array([0.02, -0.01, 0.57])]
    depth = render_depth(SyntheticScene(tips), K)
    params = FingertipParams()
    if case == "noisy":
        rng = np.random.default_rng(1)
        depth = depth + rng.normal(0, 0.0007, depth.shape).astype(np.float32)
        depth[rng.random(depth.shape) < 0.03] = 0
    if case == "paper":
        params = FingertipParams.paper()
    det = detect_fingertips(_frame(depth), params)
    labels, stats = _reference(depth, params)
    np.testing.assert_array_equal(det.labels, labels)
    for tip, row in zip(det.tips, stats, strict=False):
        assert tip.pixels == row[3]
        np.testing.assert_allclose(tip.pixel, row[4:6], atol=1e-9)


def test_bad_parameters_are_refused():
    from celhair.errors import CelHairError

    with pytest.raises(CelHairError, match="threshold"):
        FingertipParams(threshold=-1).check()
    with pytest.raises(CelHairError, match="intrinsics"):
        DepthFrame(np.zeros((10, 10)), 0, K)


def test_region_bordering_the_first_is_the_same_bump():
    # One bump with a 3 mm ridge ring on its flank (outer nearer than inner): the
    # paper's rule stops region 1 inside the ring, and the ring then seeds region 2
    # right beside it. The default rejects that second region and finds the other bump.
    h, w = 100, 200
    k = Intrinsics(w, h, 300.0, 300.0, w / 2, h / 2)
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    r1 = np.hypot(uu - 60, vv - 50)
    depth = 0.7 - 0.02 * np.exp(-(r1**2) / (2 * 10.0**2))
    depth -= 0.003 * ((r1 >= 8) & (r1 < 10))  # the ridge
    depth -= 0.016 * np.exp(-((uu - 150) ** 2 + (vv - 50) ** 2) / (2 * 8.0**2))
    depth = depth.astype(np.float32)
    paper = detect_fingertips(_frame(depth, k), FingertipParams.paper(threshold=0.01))
    assert all(abs(t.pixel[0] - 60) < 12 for t in paper.tips)  # both on the first bump
    params = FingertipParams(threshold=0.01, min_pixels=1, min_depth=0, max_depth=0, max_extent=0, border=0)
    det = detect_fingertips(_frame(depth, k), params)
    assert abs(det.tips[0].pixel[0] - 60) < 3 and abs(det.tips[1].pixel[0] - 150) < 3
    assert (det.labels == REJECTED_LABEL).any()
    labels, _ = _reference(depth, params, k)
    np.testing.assert_array_equal(det.labels, labels)
