"""Lane batches: skeletons of equal topology stepped together, one per SIMD lane, give the
forces of the numpy oracle and the RK4 path of the per-skeleton stepper."""

from __future__ import annotations

import numpy as np

from celhair.sim.hair_model import build_model
from celhair.sim.params import DynamicsParams
from celhair.sim.simulation import make_system
from tests.sim import oracle

UP = np.array([0.0, 0.0, 1.0])
G = np.array([0.0, 0.0, -9.80665])


def equal_skeletons(rng: np.random.Generator, copies: int, nodes: int = 7, odd_nodes: int = 5):
    """``copies`` random hanging skeletons of ``nodes`` nodes (one topology, so lane batches
    with padding lanes) and one of ``odd_nodes`` (stepped on its own)."""
    counts = np.array([nodes] * copies + [odd_nodes])
    steps = rng.normal(0.0, 0.01, size=(counts.sum(), 3)) + np.array([0.0, 0.0, -0.03])
    starts = np.cumsum(counts)[:-1]
    points = np.concatenate([np.cumsum(s, axis=0) for s in np.split(steps, starts)])
    points += np.repeat(rng.uniform(-0.2, 0.2, size=(counts.size, 3)), counts, axis=0)
    radius = rng.uniform(0.004, 0.02, size=points.shape[0])
    stiffness = {k: float(rng.uniform(1.0, 100.0)) for k in DynamicsParams.defaults().stiffness}
    params = DynamicsParams.defaults().replace(
        stiffness=stiffness, damping=float(rng.uniform(0, 0.01)), force_epsilon=0.0
    )
    model = build_model(points, counts, radius, params, UP)
    model.rest = model.lengths * rng.uniform(0.7, 1.3, size=model.rest.size)
    return model, params


def test_lane_batched_forces_match_the_oracle_and_the_per_skeleton_path():
    rng = np.random.default_rng(11)
    model, params = equal_skeletons(rng, copies=11)
    batched = make_system(model, params, G)
    single = make_system(model, params, G, lane_batches=False)
    assert (batched.lane_batches, single.lane_batches) == (2, 0)  # 6 + 5 lanes, padded to 8
    x = model.positions + rng.normal(0.0, 0.003, size=model.positions.shape)
    v = rng.normal(0.0, 0.5, size=x.shape)
    xt, vt = np.ascontiguousarray(x.T), np.ascontiguousarray(v.T)
    got = batched.forces(xt, vt).T
    want = oracle.forces(x, v, model.springs, model.stiffness, model.rest, model.mass, G, params.damping)
    scale = np.abs(want).max()
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(got, single.forces(xt, vt).T, rtol=0, atol=1e-13 * scale)


def test_lane_batched_rk4_matches_the_per_skeleton_rk4_with_moving_roots_and_a_collider():
    rng = np.random.default_rng(12)
    model, params = equal_skeletons(rng, copies=10)
    model.rest = model.lengths
    times = np.array([0.0, 0.02, 0.04])
    kin = model.positions[model.kinematic].reshape(1, -1)
    roots = np.concatenate([kin, kin + 0.01, kin - 0.02])  # the roots move between frames
    lowest = model.positions[model.main][:, 2].min()
    sphere = np.array([[0.0, 0.0, lowest - 0.15, 0.2]] * 3)  # reaches over the lowest nodes
    sphere[:, 2] += np.array([0.0, 0.01, 0.03])
    results = []
    for lanes in (True, False):
        system = make_system(model, params, G, lane_batches=lanes)
        system.set_root_track(times, np.ascontiguousarray(roots), "linear")
        system.set_collider_track(times, np.ascontiguousarray(sphere), np.zeros((3, 0)), "linear")
        x = np.ascontiguousarray(model.positions.T)
        v = np.zeros_like(x)
        stats = system.advance(x, v, 0.0, 0.04, 1e-4, "rk4", *oracle.TIGHT_CG)
        results.append((x, v, stats))
    (xb, vb, sb), (xs, vs, ss) = results
    assert sb["steps"] == ss["steps"] == 400
    assert sb["contacts"] == ss["contacts"] > 0
    assert np.abs(xb - model.positions.T).max() > 1e-3  # it moved
    np.testing.assert_allclose(xb, xs, rtol=0, atol=1e-12)
    np.testing.assert_allclose(vb, vs, rtol=0, atol=1e-9 * np.abs(vs).max())
