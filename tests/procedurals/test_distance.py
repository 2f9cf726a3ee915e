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


def _span_zoo(seed: int) -> Field:
    """Near-straight, looping and near-degenerate spans, one skeleton each."""
    rng = np.random.default_rng(seed)
    n = 7
    s = np.linspace(0.0, 1.0, n)[:, None]
    direction = rng.normal(size=3)
    straight = s * direction * 0.1 + rng.normal(scale=1e-5, size=(n, 3))  # bends far below the radius
    turns = np.linspace(0.0, 4.0 * np.pi, n)  # three nodes a turn: spans curl back on themselves
    loops = np.column_stack([np.cos(turns), np.sin(turns), 0.2 * turns]) * 0.03
    tiny = np.cumsum(rng.normal(scale=1e-6, size=(n, 3)), axis=0) + 0.05  # spans a micrometre long
    kinked = s * np.array([0.1, 0.0, 0.0]) + 0.1
    kinked[3] += rng.normal(scale=0.01, size=3)  # one node off an otherwise straight line
    kinked[5] = kinked[4]  # coincident nodes: a zero-length span
    walk = np.cumsum(rng.normal(scale=0.05, size=(n, 3)), axis=0) - 0.1
    shapes = [straight, loops, tiny, kinked, walk]
    sk = [
        Skeletons(path=f"/Z{i}", points=pts, counts=[n], radius=np.full(n, 0.01), weight=np.ones(n))
        for i, pts in enumerate(shapes)
    ]
    return Field(sk, distance="exact")


def test_exact_distance_equals_the_reference_refinement_within_its_bound():
    # closest_point_exact stops Newton once quadratic convergence predicts a step
    # below 1e-11; the reference stops on a measured step below 1e-10. Both must
    # agree within the stated bound, max|S'| * 1e-10, on every kind of span.
    for seed in range(8):
        field = _span_zoo(seed)
        rng = np.random.default_rng(100 + seed)
        coef = field.core.span_coefficients
        count = 5000
        ids = rng.integers(0, len(coef), count).astype(np.uint32)
        samples = oracle.evaluate(coef[ids, :3, None, :], np.linspace(0, 1, 9))
        size = np.ptp(samples, axis=2).max(axis=1)
        on = oracle.evaluate(coef[ids, :3, :], rng.uniform(0, 1, count)[:, None])
        scale = np.maximum(size, 1e-6) * rng.choice([0.001, 0.05, 0.3, 1.0, 5.0], count)
        p = (on + rng.normal(size=(count, 3)) * scale[:, None]).astype(np.float32)
        t_ref, d_ref = field.core.closest(p, ids, reference=True)
        t, d = field.core.closest(p, ids)
        speed = np.abs(oracle.evaluate(coef[ids, :3, None, :], np.linspace(0, 1, 2001), 1)).max(axis=(1, 2))
        bound = speed * np.sqrt(3) * 1e-10 + 1e-15
        assert np.all(np.abs(d - d_ref) <= bound)
        # the spans were not all solved the same trivial way: many interior roots
        assert np.mean((t > 0) & (t < 1)) > 0.3
        foot = oracle.evaluate(coef[ids, :3, :], t[:, None])
        np.testing.assert_allclose(
            np.linalg.norm(foot - p.astype(np.float64), axis=1), d, rtol=1e-9, atol=1e-15
        )


def test_closest_points_found_together_equal_each_alone_bit_for_bit():
    # A field evaluation finds the closest points of all its candidate spans at
    # once (closest_points_exact, their Newton refinements in lockstep): the same
    # t and distance, bit for bit, as each span alone, and so within the stated
    # bound of the reference refinement. Runs of 1 to 32 spans of every kind share
    # a point, near and far from them.
    for seed in range(6):
        field = _span_zoo(seed)
        rng = np.random.default_rng(200 + seed)
        coef = field.core.span_coefficients
        runs = rng.integers(1, 33, 300)
        count = int(runs.sum())
        ids = rng.integers(0, len(coef), count).astype(np.uint32)
        owner = np.repeat(np.arange(len(runs)), runs)  # the run each row belongs to
        anchor = rng.integers(0, len(coef), len(runs))
        on = oracle.evaluate(coef[anchor, :3, :], rng.uniform(0, 1, len(runs))[:, None])
        scale = rng.choice([1e-4, 0.003, 0.02, 0.1], len(runs))
        p = (on + rng.normal(size=(len(runs), 3)) * scale[:, None]).astype(np.float32)[owner]
        t, d = field.core.closest(p, ids)
        t_together, d_together = field.core.closest(p, ids, together=True)
        np.testing.assert_array_equal(t_together, t)
        np.testing.assert_array_equal(d_together, d)
        # every run was found together (consecutive runs never share a point)
        assert np.all(np.any(p[1:] != p[:-1], axis=1)[np.diff(owner) > 0])
        t_ref, d_ref = field.core.closest(p, ids, reference=True)
        speed = np.abs(oracle.evaluate(coef[ids, :3, None, :], np.linspace(0, 1, 2001), 1)).max(axis=(1, 2))
        assert np.all(np.abs(d_together - d_ref) <= speed * np.sqrt(3) * 1e-10 + 1e-15)
        assert np.mean((t > 0) & (t < 1)) > 0.15  # many interior roots were refined
