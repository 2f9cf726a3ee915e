"""The Embree span-box scene reports every box a ray crosses, with exact entry and
exit parameters, sorted by (t_enter, id): checked against a numpy slab test."""

from __future__ import annotations

import numpy as np
import pytest

from celhair._core.procedurals import SpanBoxScene


def _slab(boxes: np.ndarray, origin: np.ndarray, direction: np.ndarray, tnear: float, tfar: float):
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / direction
        ta = (boxes[:, :3] - origin) * inv
        tb = (boxes[:, 3:] - origin) * inv
    lo = np.where(np.isnan(ta), -np.inf, np.minimum(ta, tb)).max(axis=1)
    hi = np.where(np.isnan(tb), np.inf, np.maximum(ta, tb)).min(axis=1)
    t0, t1 = np.maximum(lo, tnear), np.minimum(hi, tfar)
    hit = t0 <= t1
    ids = np.flatnonzero(hit)
    order = np.lexsort((ids, t0[ids]))
    return ids[order], t0[ids][order], t1[ids][order]


@pytest.mark.parametrize("seed", range(3))
def test_every_crossed_box_is_reported_sorted(seed):
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-1, 1, size=(400, 3))
    boxes = np.concatenate([lo, lo + rng.uniform(0.01, 0.3, size=(400, 3))], axis=1).astype(np.float32)
    scene = SpanBoxScene(boxes)
    assert len(scene) == 400
    origins = rng.uniform(-2, 2, size=(300, 3)).astype(np.float32)
    targets = rng.uniform(-0.5, 0.5, size=(300, 3)).astype(np.float32)
    directions = (targets - origins).astype(np.float32)
    offsets, ids, t_enter, t_exit = scene.query_rays(origins, directions, tnear=0.0, tfar=10.0, threads=2)
    assert offsets.shape == (301,) and offsets[-1] == ids.size
    total = 0
    for i in range(300):
        s = slice(offsets[i], offsets[i + 1])
        want_ids, want_t0, want_t1 = _slab(boxes.astype(np.float64), origins[i], directions[i], 0.0, 10.0)
        np.testing.assert_array_equal(ids[s], want_ids)
        np.testing.assert_allclose(t_enter[s], want_t0, rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(t_exit[s], want_t1, rtol=1e-4, atol=1e-5)
        total += want_ids.size
    assert total > 300  # the rays do cross boxes


def test_a_ray_that_only_touches_a_box_is_reported():
    boxes = np.array([[0, 0, 0, 1, 1, 1]], dtype=np.float32)
    scene = SpanBoxScene(boxes)
    # Along the box's top face: enters at x = 0, leaves at x = 1.
    offsets, ids, t0, t1 = scene.query_rays(
        np.array([[-1, 1, 0.5]], np.float32), np.array([[1, 0, 0]], np.float32)
    )
    assert ids.tolist() == [0] and t0[0] == pytest.approx(1.0) and t1[0] == pytest.approx(2.0)
    # Through one corner only.
    offsets, ids, t0, t1 = scene.query_rays(
        np.array([[2, 0, 1]], np.float32), np.array([[-1, 1, 0]], np.float32)
    )
    assert ids.tolist() == [0] and t0[0] == pytest.approx(t1[0], abs=1e-6)


def test_tie_on_t_enter_sorts_by_id():
    boxes = np.array(
        [[0, 0, 0, 1, 1, 1], [0, -1, -1, 2, 2, 2], [0, 0.2, 0.2, 0.5, 0.8, 0.8]], dtype=np.float32
    )
    offsets, ids, t0, _ = SpanBoxScene(boxes).query_rays(
        np.array([[-1, 0.5, 0.5]], np.float32), np.array([[1, 0, 0]], np.float32)
    )
    assert ids.tolist() == [0, 1, 2] and np.allclose(t0, 1.0)


def test_point_queries_match_containment():
    rng = np.random.default_rng(7)
    lo = rng.uniform(-1, 1, size=(200, 3))
    boxes = np.concatenate([lo, lo + rng.uniform(0.05, 0.5, size=(200, 3))], axis=1).astype(np.float32)
    points = rng.uniform(-1.2, 1.2, size=(500, 3)).astype(np.float32)
    offsets, ids = SpanBoxScene(boxes).query_points(points)
    inside = ((points[:, None, :] >= boxes[None, :, :3]) & (points[:, None, :] <= boxes[None, :, 3:])).all(
        axis=2
    )
    for i in range(500):
        assert ids[offsets[i] : offsets[i + 1]].tolist() == np.flatnonzero(inside[i]).tolist()


def test_bad_boxes_are_refused():
    with pytest.raises(ValueError, match="min > max"):
        SpanBoxScene(np.array([[1, 0, 0, 0, 1, 1]], dtype=np.float32))
    with pytest.raises(ValueError, match="not finite"):
        SpanBoxScene(np.array([[np.nan, 0, 0, 1, 1, 1]], dtype=np.float32))
