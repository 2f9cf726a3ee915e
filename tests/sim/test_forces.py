"""The C++ eq. 27 forces and energies against the numpy oracle, on random configurations."""

from __future__ import annotations

import numpy as np
import pytest

from celhair.sim.hair_model import build_model
from celhair.sim.params import DynamicsParams
from celhair.sim.simulation import make_system
from tests.sim import oracle

UP = np.array([0.0, 0.0, 1.0])
G = np.array([0.0, 0.0, -9.80665])


def random_model(rng: np.random.Generator, **changes):
    """A few random wiggly skeletons with random spring constants per kind."""
    counts = rng.integers(3, 9, size=rng.integers(1, 5))
    steps = rng.normal(0.0, 0.01, size=(counts.sum(), 3)) + np.array([0.0, 0.0, -0.03])
    points = np.concatenate([np.cumsum(s, axis=0) for s in np.split(steps, np.cumsum(counts)[:-1])])
    radius = rng.uniform(0.004, 0.02, size=points.shape[0])
    stiffness = {k: float(rng.uniform(1.0, 100.0)) for k in DynamicsParams.defaults().stiffness}
    params = DynamicsParams.defaults().replace(
        stiffness=stiffness, damping=float(rng.uniform(0, 0.01)), **changes
    )
    return build_model(points, counts, radius, params, UP), params


@pytest.mark.parametrize("seed", range(8))
def test_cpp_forces_match_the_numpy_oracle(seed):
    rng = np.random.default_rng(seed)
    model, params = random_model(rng, force_epsilon=0.0)
    model.rest = model.lengths * rng.uniform(0.7, 1.3, size=model.rest.size)
    system = make_system(model, params, G)
    x = model.positions + rng.normal(0.0, 0.003, size=model.positions.shape)
    v = rng.normal(0.0, 0.5, size=x.shape)
    got = system.forces(np.ascontiguousarray(x.T), np.ascontiguousarray(v.T)).T
    want = oracle.forces(x, v, model.springs, model.stiffness, model.rest, model.mass, G, params.damping)
    scale = np.abs(want).max()
    assert scale > 0
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * scale)
    e = sum(system.energy(np.ascontiguousarray(x.T), np.ascontiguousarray(v.T)))
    e_want = oracle.energy(x, v, model.springs, model.stiffness, model.rest, model.mass, G)
    assert abs(e - e_want) <= 1e-9 * max(abs(e_want), 1e-12)


def test_forces_below_epsilon_are_zero_but_damping_stays():
    """The paper's 1e-6 rule: a tiny spring-plus-gravity force is dropped, damping is not."""
    rng = np.random.default_rng(42)
    model, params = random_model(rng, force_epsilon=1e-6, gravity=0.0)
    system = make_system(model, params, np.zeros(3))
    x = model.positions.copy()  # rest lengths = lengths: no spring force at all
    x[5] += 1e-9  # a force of ~1e-7 N on a few masses: below epsilon
    v = rng.normal(0.0, 0.1, size=x.shape)
    got = system.forces(np.ascontiguousarray(x.T), np.ascontiguousarray(v.T)).T
    np.testing.assert_allclose(got, -params.damping * v, rtol=0, atol=1e-15)
    want = oracle.forces(
        x, v, model.springs, model.stiffness, model.rest, model.mass, np.zeros(3), params.damping, 1e-6
    )
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)


def test_cpp_rk4_matches_the_numpy_rk4():
    rng = np.random.default_rng(7)
    model, params = random_model(rng, force_epsilon=0.0)
    system = make_system(model, params, G)
    x0 = model.positions + rng.normal(0.0, 0.002, size=model.positions.shape)
    x0[model.kinematic] = model.positions[model.kinematic]
    v0 = np.where(model.kinematic[:, None], 0.0, rng.normal(0.0, 0.2, size=x0.shape))
    kin = model.positions[model.kinematic].reshape(1, -1)
    system.set_root_track(np.array([0.0, 1.0]), np.repeat(kin, 2, axis=0), "linear")
    x, v = np.ascontiguousarray(x0.T), np.ascontiguousarray(v0.T)
    system.advance(x, v, 0.0, 0.01, 1e-4, "rk4", *oracle.TIGHT_CG)
    want_x, want_v = oracle.rk4_advance(x0, v0, model, G, params.damping, 1e-4, 100)
    np.testing.assert_allclose(x.T, want_x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v.T, want_v, rtol=0, atol=1e-9 * np.abs(want_v).max())
