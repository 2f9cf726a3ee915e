"""The numpy oracle of the paper's eq. 27 and of classical RK4 over it.

Written straight from the equation, independent of the C++ code:

    f_p = sum_s k_s (l_s - l_s,natural) d_s,p + m_p g - c_damp v_p

with the paper's rule that a spring-plus-gravity force below ``force_epsilon``
is zero. Also the benchmark's baseline (``benchmarks/bench_sim.py``).
"""

from __future__ import annotations

import numpy as np


def forces(x, v, springs, stiffness, rest, mass, gravity, damping, force_epsilon=0.0):
    """Eq. 27 for every mass: x, v (P, 3) -> f (P, 3)."""
    i, j = springs[:, 0], springs[:, 1]
    dx = x[j] - x[i]
    length = np.linalg.norm(dx, axis=1)
    d = dx / np.where(length > 0, length, 1.0)[:, None]  # from i toward j
    tension = (stiffness * (length - rest))[:, None] * d
    f = mass[:, None] * np.asarray(gravity, dtype=np.float64)[None, :]
    for c in range(3):
        f[:, c] += np.bincount(i, weights=tension[:, c], minlength=x.shape[0])
        f[:, c] -= np.bincount(j, weights=tension[:, c], minlength=x.shape[0])
    small = np.linalg.norm(f, axis=1) < force_epsilon
    f[small] = 0.0
    return f - damping * v


def energy(x, v, springs, stiffness, rest, mass, gravity):
    """Kinetic + gravitational + spring energy (J)."""
    length = np.linalg.norm(x[springs[:, 1]] - x[springs[:, 0]], axis=1)
    kinetic = 0.5 * float((mass * (v**2).sum(axis=1)).sum())
    potential = -float((mass * (x @ np.asarray(gravity))).sum())
    spring = 0.5 * float((stiffness * (length - rest) ** 2).sum())
    return kinetic + potential + spring


def rk4_advance(x, v, model, gravity, damping, dt, steps, force_epsilon=0.0):
    """Classical RK4 with the kinematic masses held still; returns new (x, v)."""
    free = ~model.kinematic
    inv_mass = np.where(free, 1.0 / model.mass, 0.0)[:, None]

    def accel(xs, vs):
        f = forces(
            xs, vs, model.springs, model.stiffness, model.rest, model.mass, gravity, damping, force_epsilon
        )
        return f * inv_mass

    vfree = free[:, None]
    for _ in range(steps):
        a1 = accel(x, v)
        k1x, k1v = v * vfree, a1
        a2 = accel(x + 0.5 * dt * k1x, v + 0.5 * dt * k1v)
        k2x, k2v = (v + 0.5 * dt * k1v) * vfree, a2
        a3 = accel(x + 0.5 * dt * k2x, v + 0.5 * dt * k2v)
        k3x, k3v = (v + 0.5 * dt * k2v) * vfree, a3
        a4 = accel(x + dt * k3x, v + dt * k3v)
        k4x, k4v = (v + dt * k3v) * vfree, a4
        x = x + dt / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
        v = v + dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return x, v


# CG settings tight enough that the implicit integrators' linear solves are exact to
# round-off, for tests comparing them with closed forms (a run uses the schema's).
TIGHT_CG = (1e-6, 200)
