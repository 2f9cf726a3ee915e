"""Integrator accuracy on systems with closed forms: one spring and mass (period, damping
envelope, RK4's order), and energy bookkeeping on a small hair model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from celhair._core import sim as core
from celhair.sim.balance import balance_rest_lengths
from celhair.sim.hair_model import build_model
from celhair.sim.params import DynamicsParams
from celhair.sim.simulation import make_system
from tests.sim.oracle import TIGHT_CG

M, K, REST = 0.05, 20.0, 0.1  # kg, N/m, m
OMEGA = math.sqrt(K / M)


def one_spring(damping: float = 0.0, gravity=(0.0, 0.0, 0.0)) -> core.System:
    """Mass 0 is the kinematic anchor at the origin; mass 1 hangs on one spring."""
    system = core.System(
        np.array([M, M]),
        np.array([0, -1], dtype=np.int32),
        np.array([1, 1], dtype=np.uint8),
        np.array([0], dtype=np.int32),
        np.array([1], dtype=np.int32),
        np.array([K]),
        np.array([REST]),
        np.array([0, 2], dtype=np.int64),
        tuple(gravity),
        damping,
        0.0,
    )
    system.set_root_track(np.array([0.0, 10.0]), np.zeros((2, 3)), "linear")
    return system


def trajectory(system, z0, duration, sample, dt, method="rk4"):
    x = np.zeros((3, 2))
    x[2, 1] = z0
    v = np.zeros((3, 2))
    times = np.arange(0.0, duration + 1e-12, sample)
    out = [x[2, 1]]
    for t0, t1 in zip(times[:-1], times[1:], strict=True):
        system.advance(x, v, t0, t1, dt, method, *TIGHT_CG)
        out.append(x[2, 1])
    return times, np.array(out)


def crossings(times, signal):
    """Upward zero crossings, linearly interpolated."""
    i = np.flatnonzero((signal[:-1] < 0) & (signal[1:] >= 0))
    return times[i] - signal[i] * (times[i + 1] - times[i]) / (signal[i + 1] - signal[i])


def test_period_is_two_pi_root_m_over_k():
    times, z = trajectory(one_spring(), -REST - 0.02, 3.0, 1e-3, 1e-4)
    period = np.diff(crossings(times, z + REST)).mean()
    assert period == pytest.approx(2 * math.pi * math.sqrt(M / K), rel=5e-3)
    assert period == pytest.approx(2 * math.pi * math.sqrt(M / K), rel=1e-5)  # RK4 does far better


def test_damping_envelope_is_exp_minus_ct_over_2m():
    c = 0.02
    times, z = trajectory(one_spring(damping=c), -REST - 0.02, 3.0, 2e-4, 1e-4)
    u = z + REST
    peaks = np.flatnonzero((u[1:-1] < u[:-2]) & (u[1:-1] <= u[2:])) + 1  # troughs: u < 0 extremes
    assert peaks.size >= 5
    envelope = np.abs(u[peaks]) / 0.02
    # a damped oscillator's extremes lie on A e^{-ct/2m} / cos(phase) with tan(phase) = zeta/sqrt(1-zeta^2)
    zeta = c / (2 * math.sqrt(K * M))
    want = np.exp(-c * times[peaks] / (2 * M)) / math.sqrt(1 - zeta**2)
    np.testing.assert_allclose(envelope, want, rtol=5e-3)


def test_gravity_shifts_the_equilibrium_by_mg_over_k():
    g = 9.80665
    times, z = trajectory(one_spring(damping=0.5, gravity=(0, 0, -g)), -REST, 4.0, 0.01, 1e-4)
    assert z[-1] == pytest.approx(-REST - M * g / K, abs=1e-6)


def test_rk4_converges_with_order_four():
    def error(dt):
        _, z = trajectory(one_spring(), -REST - 0.02, 0.5, 0.5, dt)
        exact = -REST - 0.02 * math.cos(OMEGA * 0.5)
        return abs(z[-1] - exact)

    e1, e2, e3 = error(4e-3), error(2e-3), error(1e-3)
    assert e1 / e2 == pytest.approx(16, rel=0.15)
    assert e2 / e3 == pytest.approx(16, rel=0.15)


@pytest.mark.parametrize("method, order", [("implicitEuler", 2), ("bdf2", 4)])
def test_stable_integrators_converge(method, order):
    def error(dt):
        _, z = trajectory(one_spring(), -REST - 0.02, 0.5, 0.5, dt, method)
        return abs(z[-1] - (-REST - 0.02 * math.cos(OMEGA * 0.5)))

    assert error(1e-3) / error(5e-4) == pytest.approx(order, rel=0.15)


def hair(damping: float, balanced: bool = True):
    """Two skeletons of the side tail with a still head, given a push. Unbalanced, the tail
    starts at its springs' rest lengths and swings about its sagged equilibrium."""
    from tests.sim.shots import tail_skeletons

    sk = tail_skeletons(2)
    params = DynamicsParams.defaults().replace(rooted_nodes=2, damping=damping, force_epsilon=0.0)
    g = np.array([0.0, 0.0, -params.gravity])
    model = build_model(sk.points, sk.counts, sk.radius, params, np.array([0.0, 0.0, 1.0]))
    if balanced:
        balance_rest_lengths(model, g)
    system = make_system(model, params, g)
    kin = model.positions[model.kinematic].reshape(1, -1)
    system.set_root_track(np.array([0.0, 10.0]), np.repeat(kin, 2, axis=0), "linear")
    x = np.ascontiguousarray(model.positions.T)
    v = np.zeros_like(x)
    # a smooth sideways push, growing along the tail (mostly the first bending mode)
    along = np.repeat(model.node_index / 11.0, 9)
    v[0] = np.where(model.kinematic, 0.0, 0.3 * along**2)
    return system, x, v


def test_undamped_energy_drift_is_tiny_and_shrinks_16x_when_dt_halves():
    def drift(dt, duration):
        """Energy change relative to the energy in motion (all kinetic at the balanced start)."""
        system, x, v = hair(0.0, balanced=False)
        e0 = sum(system.energy(x, v))
        kinetic0 = system.energy(x, v)[0]
        system.advance(x, v, 0.0, duration, dt, "rk4", *TIGHT_CG)
        return abs(sum(system.energy(x, v)) - e0) / kinetic0

    assert drift(1e-4, 1.0) < 1e-4
    coarse, fine = drift(2e-4, 0.2), drift(1e-4, 0.2)
    assert coarse > 1e-9  # well above round-off, so the ratio measures truncation
    # at least fourth order; on nearly linear oscillations RK4's energy error even goes as dt^5
    assert 14 < coarse / fine < 40


@pytest.mark.parametrize("method, dt", [("rk4", 1e-4), ("implicitEuler", 1 / 1200), ("bdf2", 1 / 600)])
def test_damped_energy_never_rises(method, dt):
    system, x, v = hair(4e-4)
    energies = [sum(system.energy(x, v))]
    steps = 2000 if method == "rk4" else 150
    for k in range(steps):
        system.advance(x, v, k * dt, (k + 1) * dt, dt, method, 1e-12, 500)
        energies.append(sum(system.energy(x, v)))
    e = np.array(energies)
    scale = e[0] - e.min() + abs(e[0])
    assert (e[0] - e[-1]) > 1e-3 * system.energy(*hair(4e-4)[1:])[0]  # it does lose energy
    assert np.diff(e).max() <= 1e-9 * scale
