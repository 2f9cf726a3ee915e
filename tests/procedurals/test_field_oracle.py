"""The C++ field against the pure-numpy oracle (tests/procedurals/oracle.py) on
seeded random grooms: values and analytic gradients to 1e-5 relative, every
spline kind, both distance methods and both primitive choices."""

from __future__ import annotations

import numpy as np
import pytest
from celhair.procedurals.field import Field

from tests.procedurals import grooms, oracle

CASES = [
    (seed, spline, mode)
    for seed, spline in enumerate(["naturalCubic", "catmullRom", "linear", "naturalCubic"])
    for mode in ("default", "paper")
]


def _oracle(field: Field, p: np.ndarray):
    a = field.arrays
    coef, curve = oracle.spans(
        a["points"].astype(np.float64),
        a["counts"],
        a["radius"].astype(np.float64),
        a["weight"].astype(np.float64),
        field.spline,
    )
    return oracle.field(
        p.astype(np.float64), coef, curve, field.threshold, distance=field.distance, primitive=field.primitive
    )


@pytest.mark.parametrize("seed,spline,mode", CASES)
def test_field_matches_numpy_oracle(seed, spline, mode):
    sk = grooms.random_groom(100 + seed, curves=6, nodes=6)
    sk.spline = spline
    field = Field([sk], mode=mode)
    p = grooms.sample_points(sk, 1500, seed)
    value, grad = field.value_grad(p)
    want, want_grad = _oracle(field, p)
    assert np.count_nonzero(want > -sk.threshold) > 500  # most points are inside some kernel
    scale = max(1.0, float(np.abs(want).max()))
    np.testing.assert_allclose(value, want, rtol=1e-5, atol=1e-5 * scale)
    gscale = float(np.abs(want_grad).max())
    np.testing.assert_allclose(grad, want_grad, rtol=1e-5, atol=1e-5 * gscale)
    np.testing.assert_array_equal(field.value(p), value)


@pytest.mark.parametrize("mode", ["default", "paper"])
def test_gradient_matches_central_differences(mode):
    sk = grooms.random_groom(11)
    field = Field([sk], mode=mode, distance="exact")  # paper's fixed iterations are not smooth in p
    p = grooms.sample_points(sk, 400, 5).astype(np.float64)
    _, grad = field.value_grad(p)
    h = 1e-4 * sk.radius.mean()
    fd = np.zeros_like(p)
    a = field.arrays
    coef, curve = oracle.spans(a["points"], a["counts"], a["radius"], a["weight"], field.spline)
    for k in range(3):
        step = np.zeros(3)
        step[k] = h
        plus, _ = oracle.field(p + step, coef, curve, field.threshold, primitive=field.primitive)
        minus, _ = oracle.field(p - step, coef, curve, field.threshold, primitive=field.primitive)
        fd[:, k] = (plus - minus) / (2 * h)
    # Kinks of the kernel (x = 1/3 is C1, x = 1 is C1) keep central differences
    # accurate to O(h); compare everywhere with a tolerance of a few h * |f''|.
    err = np.linalg.norm(grad - fd, axis=1)
    scale = np.abs(fd).max()
    assert np.percentile(err, 99) < 2e-3 * scale
    assert np.median(err) < 1e-4 * scale


def test_culling_visits_only_nearby_spans():
    """Points far from every box read f = -threshold without touching a span."""
    sk = grooms.random_groom(5)
    field = Field([sk])
    far = np.full((10, 3), 10.0, np.float32)
    np.testing.assert_array_equal(field.value(far), np.float32(-sk.threshold))
    np.testing.assert_array_equal(field.dominant_curve(far), np.full(10, 2**32 - 1))


def test_dominant_curve_is_the_nearest_skeleton_on_it():
    sk = grooms.random_groom(9, curves=4)
    field = Field([sk])
    off = sk.offsets
    p = np.array([sk.points[off[c] + 2] for c in range(4)], np.float32)
    np.testing.assert_array_equal(field.dominant_curve(p), np.arange(4))


def test_batches_are_identical_on_any_thread_count():
    sk = grooms.random_groom(8)
    p = grooms.sample_points(sk, 100_000, 1)
    one = Field([sk], threads=1)
    two = Field([sk], threads=2)
    np.testing.assert_array_equal(one.value(p), two.value(p))
    np.testing.assert_array_equal(one.value_grad(p)[1], two.value_grad(p)[1])
    np.testing.assert_array_equal(one.dominant_curve(p), two.dominant_curve(p))
