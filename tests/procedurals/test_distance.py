"""Closest points on a span: the exact method against brute force, and the paper's
section 6.2.1 method against the exact one."""

from __future__ import annotations

import numpy as np
from celhair.procedurals.field import Field
from celhair.schemas.skeleton import Skeletons

from tests.procedurals import oracle


def _wild_field(seed: int, distance: str) -> Field:
    """Strongly bent spans (nodes a random walk with large turns) to stress root isolation."""
    rng = np.random.default_rng(seed)
    pts = np.cumsum(rng.normal(scale=0.05, size=(8, 3)), axis=0)
    sk = Skeletons(path="/W", points=pts, counts=[8], radius=np.full(8, 0.02), weight=np.ones(8))
    return Field([sk], distance=distance)


def test_exact_distance_is_the_global_minimum():
    for seed in range(4):
        field = _wild_field(seed, "exact")
        m = field.span_count
        rng = np.random.default_rng(seed)
        p = rng.normal(scale=0.08, size=(300, 3)).astype(np.float32) + field.arrays["points"].mean(axis=0)
        ids = rng.integers(0, m, 300).astype(np.uint32)
        t, d = field.core.closest(p, ids)
        coef = field.core.span_coefficients[ids]
        grid = np.linspace(0, 1, 20001)
        xyz = oracle.evaluate(coef[:, :3, None, :], grid)  # (P, 3, G)
        brute = np.sqrt(((xyz - p.astype(np.float64)[:, :, None]) ** 2).sum(axis=1)).min(axis=1)
        # never worse than a dense sample, and at most the sampling error below it
        assert np.all(d <= brute + 1e-12)
        speed = np.abs(oracle.evaluate(coef[:, :3, None, :], grid, 1)).max(axis=(1, 2)) * np.sqrt(3)
        assert np.all(brute - d <= speed * (0.5 / 20000) ** 1 + 1e-12)
        foot = oracle.evaluate(coef[:, :3, :], t[:, None])
        np.testing.assert_allclose(np.linalg.norm(foot - p, axis=1), d, rtol=1e-6)


def test_paper_method_agrees_on_gentle_spans_and_never_beats_exact():
    field_e = _wild_field(1, "exact")
    field_p = _wild_field(1, "paper")
    rng = np.random.default_rng(3)
    p = rng.normal(scale=0.08, size=(2000, 3)).astype(np.float32) + field_e.arrays["points"].mean(axis=0)
    ids = rng.integers(0, field_e.span_count, 2000).astype(np.uint32)
    _, de = field_e.core.closest(p, ids)
    _, dp = field_p.core.closest(p, ids)
    assert np.all(dp >= de - 1e-9)  # exact is the minimum
    assert np.median(dp - de) < 1e-9  # and the paper's method usually finds it
