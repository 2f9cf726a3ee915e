"""Seeded property test of the local Lipschitz bound: on random segments through
random grooms, |f(p) - f(q)| <= L |p - q| for every pair of points along them."""

from __future__ import annotations

import numpy as np
import pytest
from celhair.procedurals.field import Field

from tests.procedurals import grooms

SAMPLES = 257


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("mode", ["default", "paper"])
def test_lipschitz_bound_holds_along_random_segments(seed, mode):
    rng = np.random.default_rng(1000 + seed)
    sk = grooms.random_groom(seed, curves=6, nodes=6)
    sk.spline = ("naturalCubic", "catmullRom", "linear", "naturalCubic")[seed]
    field = Field([sk], mode=mode, distance="exact")
    m = 300
    a = grooms.sample_points(sk, m, seed)
    direction = rng.normal(size=(m, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    length = rng.uniform(0.1, 3.0, m) * sk.radius.mean()
    b = (a + direction * length[:, None]).astype(np.float32)
    bound = field.lipschitz(a, b)
    s = np.linspace(0.0, 1.0, SAMPLES)
    pts = (a[:, None, :] + s[None, :, None] * (b - a)[:, None, :]).astype(np.float32)
    f = field.value(pts.reshape(-1, 3)).reshape(m, SAMPLES).astype(np.float64)
    step = np.linalg.norm(np.diff(pts.astype(np.float64), axis=1), axis=2)
    # Consecutive pairs (which by the triangle inequality cover every pair) with a
    # float32 rounding allowance on f.
    slack = 4e-7 * (1.0 + np.abs(f[:, 1:]))
    assert np.all(np.abs(np.diff(f, axis=1)) <= bound[:, None] * step + slack)
    # The bound is not vacuous: it is within a modest factor of the steepest slope
    # seen on segments that cross the surface.
    slope = np.abs(np.diff(f, axis=1)).max(axis=1) / step.max(axis=1)
    crossing = (f.max(axis=1) > 0) & (f.min(axis=1) < 0)
    assert crossing.sum() > 30
    assert np.median(bound[crossing] / slope[crossing]) < 5.0


def test_lipschitz_is_zero_away_from_every_span_and_at_most_2w_over_r():
    sk = grooms.random_groom(2)
    field = Field([sk])
    far_a = np.full((4, 3), 5.0, np.float32)
    np.testing.assert_array_equal(field.lipschitz(far_a, far_a + 0.1), 0.0)
    # Constant radius and weight: each curve contributes at most 2 w / r.
    sk.radius[:] = 0.02
    sk.weight[:] = 1.0
    field = Field([sk])
    a = sk.points.astype(np.float32)  # on the skeletons
    bound = field.lipschitz(a, a + np.float32(0.01))
    assert np.all(bound <= sk.curve_count * 2.0 / 0.02 * (1 + 1e-5))
    assert np.all(bound > 0)
