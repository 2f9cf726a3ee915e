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
