"""The field's construction: the cell grid lists exactly the spans that can matter,
and the build gives the same field on any number of threads."""

from __future__ import annotations

import numpy as np
import pytest

from celhair._core import procedurals as core
from tests.procedurals import grooms


def _core_field(sk, threads: int, primitive: str = "curve"):
    return core.BlobbyField(
        sk.points.astype(np.float32),
        sk.counts.astype(np.int32),
        sk.radius.astype(np.float32),
        sk.weight.astype(np.float32),
        sk.threshold,
        primitive=primitive,
        threads=threads,
    )


def _head_like_groom():
    """Many overlapping skeletons, so cells list many spans of many curves."""
    return grooms.random_groom(7, curves=120, nodes=12, radius=0.012)


def test_cell_grid_lists_every_span_whose_box_holds_the_point_and_that_reaches_it():
    sk = _head_like_groom()
    field = _core_field(sk, threads=0)
    points = grooms.sample_points(sk, 4000, seed=3)
    offsets, ids = field.candidates(points)
    box_offsets, box_ids = field.boxes.query_points(points)
    r_max = field.span_bezier[:, 3, :].max(axis=1)
    dropped_total = 0
    for i in range(len(points)):
        listed = ids[offsets[i] : offsets[i + 1]]
        in_box = box_ids[box_offsets[i] : box_offsets[i + 1]]
        assert np.all(np.diff(listed.astype(np.int64)) > 0)
        assert np.isin(listed, in_box).all(), f"point {i} lists a span whose box misses it"
        dropped = np.setdiff1d(in_box, listed)
        if len(dropped):
            dropped_total += len(dropped)
            _, distance = field.closest(
                np.repeat(points[i : i + 1], len(dropped), 0), dropped.astype(np.uint32)
            )
            assert np.all(distance >= r_max[dropped]), f"point {i}: a span that reaches it is not listed"
    assert dropped_total > 0  # the reach test did drop spans, so the check above ran


@pytest.mark.parametrize("primitive", ["curve", "span"])
def test_build_on_many_threads_gives_the_field_of_one_bit_for_bit(primitive):
    sk = _head_like_groom()
    one = _core_field(sk, threads=1, primitive=primitive)
    points = grooms.sample_points(sk, 20000, seed=5)
    ref_value, ref_grad = one.value_grad(points, threads=1)
    ref_candidates = one.candidates(points)
    a, b = points[:-1], points[1:]
    ref_lipschitz = one.lipschitz(a, b, threads=1)
    assert (ref_value > 0).any() and (ref_value < 0).any()  # points inside and outside the hair
    for threads in (2, 3, 8):
        many = _core_field(sk, threads=threads, primitive=primitive)
        value, grad = many.value_grad(points, threads=1)
        np.testing.assert_array_equal(value, ref_value)
        np.testing.assert_array_equal(grad, ref_grad)
        np.testing.assert_array_equal(many.lipschitz(a, b, threads=1), ref_lipschitz)
        for got, want in zip(many.candidates(points), ref_candidates, strict=True):
            np.testing.assert_array_equal(got, want)


def _edited(sk, curves, offset, radius_scale):
    """sk's arrays with the middle nodes of `curves` moved and one node's radius scaled."""
    points, radius = sk.points.astype(np.float32).copy(), sk.radius.astype(np.float32).copy()
    first = np.concatenate([[0], np.cumsum(sk.counts)[:-1]])
    for c in curves:
        points[first[c] + 2 : first[c] + sk.counts[c] - 2] += np.float32(offset)
        radius[first[c] + 3] *= np.float32(radius_scale)
    return points, radius


@pytest.mark.parametrize(
    "curves, offset, primitive",
    [
        ([3], 0.004, "curve"),  # a small drag
        ([0, 50, 119], 0.02, "curve"),  # several curves, farther
        ([7, 8], 0.01, "span"),
        ([5], 0.5, "curve"),  # out of the previous grid: built from scratch
    ],
)
def test_a_field_rebuilt_for_changed_curves_evaluates_as_one_built_afresh(curves, offset, primitive):
    sk = _head_like_groom()
    counts, weight = sk.counts.astype(np.int32), sk.weight.astype(np.float32)
    before = _core_field(sk, threads=0, primitive=primitive)
    points, radius = _edited(sk, curves, offset, 1.6)
    changed = np.array(curves, dtype=np.uint32)
    rebuilt = before.with_changed_curves(points, counts, radius, weight, 0.3, changed)
    fresh = core.BlobbyField(points, counts, radius, weight, 0.3, primitive=primitive)
    moved = grooms.sample_points(sk, 10000, seed=9)
    near_edit = points[np.isin(np.repeat(np.arange(len(counts)), counts), curves)]
    rng = np.random.default_rng(4)
    near_edit = (near_edit[rng.integers(0, len(near_edit), 10000)] + rng.normal(0, 0.01, (10000, 3))).astype(
        np.float32
    )
    test_points = np.concatenate([moved, near_edit])
    value, grad = rebuilt.value_grad(test_points)
    want_value, want_grad = fresh.value_grad(test_points)
    assert not np.array_equal(value, before.value(test_points))  # the edit changed the field
    np.testing.assert_array_equal(value, want_value)
    np.testing.assert_array_equal(grad, want_grad)
    a, b = test_points[:-1], test_points[1:]
    np.testing.assert_array_equal(rebuilt.lipschitz(a, b), fresh.lipschitz(a, b))
    np.testing.assert_array_equal(rebuilt.dominant_curve(test_points), fresh.dominant_curve(test_points))
    np.testing.assert_array_equal(rebuilt.span_bezier, fresh.span_bezier)
    np.testing.assert_array_equal(rebuilt.span_boxes, fresh.span_boxes)
    assert rebuilt.threshold == np.float32(0.3)


def test_an_edit_rebuilt_and_undone_lists_every_cell_as_the_field_before_it():
    # A rebuild keeps the previous grid, copying whole x slabs and runs of cells that no
    # changed span meets and listing the rest again: undoing the edit by a second
    # rebuild gives back the first field's cell lists exactly, so every copied and
    # relisted cell is what a build on that grid lists.
    sk = _head_like_groom()
    counts, weight = sk.counts.astype(np.int32), sk.weight.astype(np.float32)
    before = _core_field(sk, threads=0)
    points, radius = _edited(sk, [3, 50], 0.004, 1.6)
    changed = np.array([3, 50], dtype=np.uint32)
    edited = before.with_changed_curves(points, counts, radius, weight, sk.threshold, changed)
    undone = edited.with_changed_curves(
        sk.points.astype(np.float32), counts, sk.radius.astype(np.float32), weight, sk.threshold, changed
    )
    rng = np.random.default_rng(5)
    near = points[np.isin(np.repeat(np.arange(len(counts)), counts), [3, 50])]
    near = near[rng.integers(0, len(near), 5000)] + rng.normal(0, 0.01, (5000, 3))
    test_points = np.concatenate([grooms.sample_points(sk, 5000, seed=8), near.astype(np.float32)])
    want_offsets, want_ids = before.candidates(test_points)
    offsets, ids = edited.candidates(test_points)
    # the edit moved spans
    assert not (np.array_equal(offsets, want_offsets) and np.array_equal(ids, want_ids))
    offsets, ids = undone.candidates(test_points)
    np.testing.assert_array_equal(offsets, want_offsets)
    np.testing.assert_array_equal(ids, want_ids)
    np.testing.assert_array_equal(undone.value(test_points), before.value(test_points))


def test_a_rebuild_with_other_node_counts_is_a_field_built_afresh():
    sk = _head_like_groom()
    before = _core_field(sk, threads=0)
    keep = np.ones(len(sk.points), bool)
    keep[5] = False  # curve 0 loses a node
    counts = sk.counts.astype(np.int32).copy()
    counts[0] -= 1
    args = [sk.points[keep].astype(np.float32), counts, sk.radius[keep].astype(np.float32)]
    args += [sk.weight[keep].astype(np.float32), sk.threshold]
    rebuilt = before.with_changed_curves(*args, np.array([0], np.uint32))
    fresh = core.BlobbyField(*args)
    points = grooms.sample_points(sk, 5000, seed=2)
    assert rebuilt.span_count == before.span_count - 1
    np.testing.assert_array_equal(rebuilt.value(points), fresh.value(points))


def test_a_rebuild_names_the_bad_node_of_a_changed_curve_as_the_whole_field_does():
    sk = _head_like_groom()
    before = _core_field(sk, threads=0)
    points = sk.points.astype(np.float32).copy()
    points[12 * 40 + 5, 1] = np.nan  # curve 40, node 485 of the field
    args = (
        points,
        sk.counts.astype(np.int32),
        sk.radius.astype(np.float32),
        sk.weight.astype(np.float32),
        0.3,
    )
    with pytest.raises(ValueError, match="node 485 of curve 40 has a non-finite y"):
        core.BlobbyField(*args)
    with pytest.raises(ValueError, match="node 485 of curve 40 has a non-finite y"):
        before.with_changed_curves(*args, np.array([40], np.uint32))
