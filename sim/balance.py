"""Rest lengths balanced against gravity (the paper's section 8.2, eq. 28).

At the authored pose every free mass p must be in equilibrium::

    sum_s k_s (l_s,initial - l_s,natural) d_s,p + m_p g = 0        (28)

With the tension t_s = k_s (l_s,initial - l_s,natural) of each spring this is a
linear system A t = -m g, three rows per free mass and one column per spring.
There are more springs than equations, so, as in the paper, the least-norm
solution is taken through the SVD pseudo-inverse; then
l_s,natural = l_s,initial - t_s / k_s. Skeletons are independent, so each is
solved on its own (a few hundred unknowns); skeletons of one size share a stacked
SVD. The SVDs are small, so BLAS runs them on one thread: on a loaded machine
threads spinning for BLAS work slowed a whole simulation several times over.
Wisp springs join skeletons and keep their
authored length (no tension at rest).

A pose that needs a rest length <= 0 cannot be balanced by springs and is
rejected with the skeleton named.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from threadpoolctl import threadpool_limits

from celhair.errors import CelHairError
from celhair.sim.hair_model import KIND_NAMES, PER_NODE, WISP, HairModel

RCOND = 1e-12  # singular values below this fraction of the largest are treated as zero


@dataclasses.dataclass
class BalanceReport:
    """How well eq. 28 holds after balancing.

    residual : largest remaining force on a free mass, N.
    relative_residual : residual / largest gravity force on a mass.
    min_rest_ratio : smallest natural / initial length over the springs.
    """

    residual: float
    relative_residual: float
    min_rest_ratio: float


def _skeleton_system(model: HairModel, g: np.ndarray, masses: np.ndarray, springs: np.ndarray):
    """A (3 free, S) and b for one skeleton's masses (sorted) and springs."""
    free = masses[~model.kinematic[masses]]
    row = np.full(model.positions.shape[0], -1)
    row[free] = np.arange(free.size)
    i, j = model.springs[springs, 0], model.springs[springs, 1]
    d = model.positions[j] - model.positions[i]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    A = np.zeros((3 * free.size, springs.size))
    cols = np.arange(springs.size)
    for end, sign in ((i, 1.0), (j, -1.0)):  # d_s,p points from p to the other end
        r = row[end]
        ok = r >= 0
        for c in range(3):
            A[3 * r[ok] + c, cols[ok]] = sign * d[ok, c]
    b = -np.repeat(model.mass[free], 3) * np.tile(g, free.size)
    return A, b


def pseudo_inverse_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x = A^+ b for stacked A (..., m, n), b (..., m) through the thin SVD: the least-norm
    least-squares solution, singular values below RCOND times the largest dropped."""
    with threadpool_limits(limits=1, user_api="blas"):
        u, s, vt = np.linalg.svd(A, full_matrices=False)
    keep = s > RCOND * s.max(axis=-1, keepdims=True)
    inv = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
    coeff = np.einsum("...ji,...j->...i", u, b) * inv
    return np.einsum("...ji,...j->...i", vt, coeff)


def balance_rest_lengths(
    model: HairModel, gravity: np.ndarray, *, prim: str = "", file: str | None = None
) -> BalanceReport:
    """Solve eq. 28 per skeleton and set ``model.rest`` to the natural lengths.

    Raises CelHairError when a spring would need a rest length of zero or less.
    """
    g = np.asarray(gravity, dtype=np.float64).reshape(3)
    lengths = model.lengths
    spring_curve = model.node_curve[model.springs[:, 0] // PER_NODE]
    internal = model.kind != WISP
    mass_curve = np.repeat(model.node_curve, PER_NODE)
    groups: dict[tuple[int, int], list] = {}
    for curve in range(int(model.node_curve.max(initial=-1)) + 1):  # one small system per skeleton
        masses = np.flatnonzero(mass_curve == curve)
        springs = np.flatnonzero(internal & (spring_curve == curve))
        A, b = _skeleton_system(model, g, masses, springs)
        if A.size:
            groups.setdefault(A.shape, []).append((springs, A, b))
    tension = np.zeros(model.springs.shape[0])
    residual = 0.0
    for group in groups.values():  # skeletons of one size: one stacked SVD
        A = np.stack([item[1] for item in group])
        b = np.stack([item[2] for item in group])
        t = pseudo_inverse_solve(A, b)
        r = np.einsum("cij,cj->ci", A, t) - b
        residual = max(residual, float(np.linalg.norm(r.reshape(r.shape[0], -1, 3), axis=2).max()))
        for (springs, _, _), ts in zip(group, t, strict=True):
            tension[springs] = ts
    rest = lengths - tension / np.where(model.stiffness > 0, model.stiffness, 1.0)
    ratio = rest / np.where(lengths > 0, lengths, 1.0)
    bad = np.flatnonzero(rest <= 0)
    if bad.size:
        s = int(bad[np.argmin(ratio[bad])])
        curve = int(spring_curve[s])
        raise CelHairError(
            f"balancing gravity (eq. 28) needs a non-positive rest length ({rest[s]:.3g} m) for a "
            f"{KIND_NAMES[model.kind[s]]} spring of skeleton {curve}",
            file=file,
            prim=prim,
            fix="raise the spring constants (celhair:dynamics:stiffness:*), lower "
            "celhair:dynamics:massPerNode, or set celhair:dynamics:balanceRestLengths = false",
        )
    model.rest = rest
    weight = float(model.mass.max(initial=0.0) * np.linalg.norm(g))
    return BalanceReport(
        residual=residual,
        relative_residual=residual / weight if weight > 0 else 0.0,
        min_rest_ratio=float(ratio.min(initial=1.0)),
    )
