"""Analytic shapes: the iso radius of one straight skeleton (a smooth tube in the
default, bulging at the nodes in paper mode) and the split/merge of two parallel
skeletons at the analytic merge distance (paper figure 5)."""

from __future__ import annotations

import numpy as np
import pytest
from celhair.procedurals.field import Field
from celhair.schemas.skeleton import Skeletons

R = 0.02
T = 0.35
X_ISO = 1.0 - np.sqrt(T / 1.5)  # 1.5 (1 - x)^2 = T: one primitive's iso radius / r
X_NODE = 1.0 - np.sqrt(T / 3.0)  # two spans at the same distance: 2 * 1.5 (1 - x)^2 = T


def _straight(
    nodes: int = 8, spacing: float = 0.03, spline: str = "naturalCubic", x: float = 0.0
) -> Skeletons:
    z = np.arange(nodes) * spacing
    pts = np.stack([np.full(nodes, x), np.zeros(nodes), z], axis=1)
    return Skeletons(
        path="/S",
        points=pts,
        counts=[nodes],
        radius=np.full(nodes, R),
        weight=np.ones(nodes),
        threshold=T,
        spline=spline,
    )


def iso_radius(field: Field, z: np.ndarray, direction=(1.0, 0.0, 0.0)) -> np.ndarray:
    """Radius where f crosses 0 along the ray from the z axis, by bisection in batches."""
    d = np.asarray(direction) / np.linalg.norm(direction)
    lo, hi = np.zeros_like(z), np.full_like(z, R)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        p = np.stack([mid * d[0], mid * d[1], z + mid * d[2]], axis=1)
        inside = field.value(p) > 0
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    return 0.5 * (lo + hi)


@pytest.mark.parametrize("spline", ["naturalCubic", "catmullRom", "linear"])
def test_default_straight_skeleton_is_a_tube_of_constant_radius(spline):
    sk = _straight(spline=spline)
    field = Field([sk])
    z = np.linspace(0.0, sk.points[-1, 2], 701)  # nodes, spans, both ends' equators
    for direction in ((1, 0, 0), (0.3, -0.8, 0)):
        radius = iso_radius(field, z, direction)
        assert np.abs(radius - X_ISO * R).max() < 1e-4 * R


def test_paper_mode_bulges_at_every_node():
    sk = _straight()
    field = Field([sk], mode="paper")
    nodes = sk.points[1:-1, 2]
    mids = 0.5 * (sk.points[1:-2, 2] + sk.points[2:-1, 2])
    at_nodes = iso_radius(field, nodes)
    at_mids = iso_radius(field, mids)
    np.testing.assert_allclose(at_nodes, X_NODE * R, rtol=1e-5)  # both spans at distance D: closed form
    assert at_nodes.min() > at_mids.max() + 0.05 * R  # a bulge at each node
    assert at_nodes.min() > X_ISO * R + 0.1 * R  # fatter than the default tube there
    # The default on the same skeleton has none.
    np.testing.assert_allclose(iso_radius(Field([sk]), nodes), X_ISO * R, atol=1e-4 * R)


def _pair(half_gap: float) -> Field:
    a, b = _straight(x=-half_gap), _straight(x=half_gap)
    both = Skeletons(
        path="/Pair",
        points=np.concatenate([a.points, b.points]),
        counts=[8, 8],
        radius=np.full(16, R),
        weight=np.ones(16),
        threshold=T,
    )
    return Field([both])


def _components_between(field: Field, half_gap: float, z: float) -> int:
    """Connected runs of f > 0 along the line through the two skeletons at height z."""
    x = np.linspace(-half_gap, half_gap, 4001)
    p = np.stack([x, np.zeros_like(x), np.full_like(x, z)], axis=1)
    inside = field.value(p) > 0
    return int(inside[0]) + int(np.count_nonzero(inside[1:] & ~inside[:-1]))


def test_split_and_merge_at_the_analytic_distance():
    # Mid-point field: 2 f_density(s / r) - T = 0 gives the merge half-gap s*.
    s_star = R * X_NODE
    z = 0.105  # mid-span, far from the ends
    for factor, expected in ((0.3, 1), (0.8, 1), (0.995, 1), (1.005, 2), (1.2, 2), (1.8, 2)):
        s = factor * s_star
        assert _components_between(_pair(s), s, z) == expected, factor
    # Far apart, each skeleton is its own tube of the single-skeleton radius.
    far = _pair(3 * R)
    x = np.linspace(-4.5 * R, 4.5 * R, 9001)
    inside = far.value(np.stack([x, np.zeros_like(x), np.full_like(x, z)], axis=1)) > 0
    width = np.count_nonzero(inside) * (x[1] - x[0]) / 2  # one tube's diameter
    assert width == pytest.approx(2 * X_ISO * R, abs=2 * (x[1] - x[0]))
    assert _components_between(far, 4.5 * R, z) == 2
    # At s* the mid-point is on the surface.
    mid = _pair(s_star).value(np.array([[0.0, 0.0, z]]))
    assert abs(float(mid[0])) < 1e-5
