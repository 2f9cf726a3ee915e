"""Rest lengths balanced against gravity (the paper's section 8.2, eq. 28).

At the authored pose every free mass p must be in equilibrium::

    sum_s k_s (l_s,initial - l_s,natural) d_s,p + m_p g = 0        (28)

With the tension t_s = k_s (l_s,initial - l_s,natural) of each spring this is a
linear system A t = -m g, three rows per free mass and one column per spring.
There are more springs than equations; then l_s,natural = l_s,initial - t_s / k_s.
Skeletons are independent, so each is solved on its own. Wisp springs join
skeletons and keep their authored length (no tension at rest). Two methods:

``paper``
    As in the paper: the least-norm solution through the dense SVD
    pseudo-inverse (singular values below RCOND of the largest dropped);
    skeletons of one size share a stacked SVD. The SVDs are small, so BLAS runs
    them on one thread: on a loaded machine threads spinning for BLAS work
    slowed a whole simulation several times over. Dense, so its memory grows with
    the square of a skeleton's length: a size that cannot fit is refused up
    front with the number.
``robust`` (default)
    The same least-norm solution, t = A^T (A A^T + mu I)^-1 b, from a sparse
    factorisation of A A^T (banded for a chain; a 10,000-node chain takes
    under 1 GB, 100,000 nodes still exhaust SuperLU's memory), with
    mu = (tau sigma_max)^2. tau climbs the ladder TAU_LADDER from 0
    (the exact pseudo-inverse, with iterative refinement) until every rest length
    stays at least REST_FLOOR of its authored length. A nearly singular system
    (the side tail without two-ring springs: condition 3e7) otherwise needs
    tensions 40,000 times a mass's weight and negative rest lengths; damping its
    weakest modes trades them for a small residual force, reported, under which
    the pose settles slightly instead of the run failing.

A pose that needs a rest length <= 0 (paper) or below the floor at every tau
(robust) cannot be balanced by springs and is rejected with the skeleton named.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from threadpoolctl import threadpool_limits

from celhair.errors import CelHairError
from celhair.sim.hair_model import KIND_NAMES, PER_NODE, WISP, HairModel

RCOND = 1e-12  # singular values below this fraction of the largest are treated as zero
METHODS = ("robust", "paper")
TAU_LADDER = (0.0, 1e-6, 1e-5, 3e-5, 1e-4, 3e-4, 1e-3, 1e-2, 1e-1)
REFINEMENTS = 2
REST_FLOOR = 0.5  # robust: a spring may shorten to half its authored length to carry the weight
DENSE_BYTES_PER_ENTRY = 8 * 4  # A, U, V^T and the SVD's workspace, float64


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
    method: str = "paper"
    tau: float = 0.0  # largest regularisation used (robust); 0 = the exact pseudo-inverse
    compressed_fraction: float = 0.0  # share of springs whose rest length exceeds their length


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


def _sparse_system(model: HairModel, g: np.ndarray, masses: np.ndarray, springs: np.ndarray):
    """The same A (as a sparse CSR matrix) and b as :func:`_skeleton_system`, built
    without a dense array: two entries of three per spring."""
    from scipy import sparse

    free = masses[~model.kinematic[masses]]
    row = np.full(model.positions.shape[0], -1)
    row[free] = np.arange(free.size)
    i, j = model.springs[springs, 0], model.springs[springs, 1]
    d = model.positions[j] - model.positions[i]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    rows, cols, vals = [], [], []
    for end, sign in ((i, 1.0), (j, -1.0)):
        r = row[end]
        ok = np.flatnonzero(r >= 0)
        for c in range(3):
            rows.append(3 * r[ok] + c)
            cols.append(ok)
            vals.append(sign * d[ok, c])
    A = sparse.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(3 * free.size, springs.size),
    )
    b = -np.repeat(model.mass[free], 3) * np.tile(g, free.size)
    return A, b


def regularised_least_norm(A, b: np.ndarray, tau: float) -> np.ndarray:
    """t = A^T (A A^T + mu I)^-1 b with mu = (tau sigma_max)^2 (sigma_max bounded
    above by Gershgorin on A A^T), from a sparse LU; tau = 0 is the exact
    least-norm solution, refined against round-off."""
    from scipy import sparse
    from scipy.sparse.linalg import splu

    normal = (A @ A.T).tocsc()
    sigma_max2 = float(abs(normal).sum(axis=1).max()) if normal.nnz else 1.0
    matrix = (normal + (tau * tau * sigma_max2) * sparse.identity(normal.shape[0], format="csc")).tocsc()
    # Symmetric positive (semi)definite: a symmetric minimum-degree ordering without
    # pivoting keeps the fill of a chain's banded matrix linear in its length (COLAMD,
    # splu's default, filled 1.5 times more and ran out of memory at 100,000 nodes).
    lu = splu(matrix, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    t = A.T @ lu.solve(b)
    if tau == 0.0:  # refine t itself: the normal equations alone square the condition number
        for _ in range(REFINEMENTS):
            t += A.T @ lu.solve(b - A @ t)
    return t


def dense_balance_bytes(model: HairModel) -> int:
    """Memory the paper's dense SVD needs for the largest skeleton."""
    counts = np.bincount(model.node_curve, minlength=1).astype(np.int64) * PER_NODE
    springs = np.bincount(model.node_curve[model.springs[:, 0] // PER_NODE], minlength=counts.size)
    return int((3 * counts * springs.astype(np.int64)).max(initial=0)) * DENSE_BYTES_PER_ENTRY


def memory_limit_bytes() -> int:
    """Half the machine's physical memory: what one solve may take."""
    import os

    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2


def _paper_tensions(model, g, skeletons, prim, file):
    need = dense_balance_bytes(model)
    if need > memory_limit_bytes():
        raise CelHairError(
            f"the paper's dense balance (eq. 28, SVD pseudo-inverse) needs {need / 2**30:.3g} GiB for the "
            f"longest skeleton, more than the {memory_limit_bytes() / 2**30:.3g} GiB it may use",
            file=file,
            prim=prim,
            fix="use the default robust balance (sparse), or split the skeleton",
        )
    groups: dict[tuple[int, int], list] = {}
    for masses, springs in skeletons:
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
    return tension, residual, 0.0


def _robust_tensions(model, g, skeletons, prim, file):
    lengths, k = model.lengths, np.where(model.stiffness > 0, model.stiffness, 1.0)
    tension = np.zeros(model.springs.shape[0])
    residual, tau_used = 0.0, 0.0
    for masses, springs in skeletons:
        A, b = _sparse_system(model, g, masses, springs)
        if A.shape[0] == 0 or A.shape[1] == 0:
            continue
        for tau in TAU_LADDER:
            try:
                t = regularised_least_norm(A, b, tau)
            except RuntimeError:  # exactly singular at this tau: regularise more
                t = np.full(A.shape[1], np.nan)
                continue
            except MemoryError:
                raise CelHairError(
                    f"balancing gravity (eq. 28) for a skeleton of {masses.size // PER_NODE} nodes ran out "
                    f"of memory in the sparse factorisation ({A.shape[0]} equations)",
                    file=file,
                    prim=prim,
                    fix="split the skeleton into shorter curves, or set "
                    "celhair:dynamics:balanceRestLengths = false",
                ) from None
            rest = lengths[springs] - t / k[springs]
            if np.isfinite(t).all() and (rest >= REST_FLOOR * lengths[springs]).all():
                break
        if not np.isfinite(t).all():
            raise CelHairError(
                "balancing gravity (eq. 28) found no finite tensions for a skeleton",
                file=file,
                prim=prim,
                fix="check the skeleton for coincident nodes, or set "
                "celhair:dynamics:balanceRestLengths = false",
            )
        tension[springs] = t
        tau_used = max(tau_used, tau)
        r = (A @ t - b).reshape(-1, 3)
        residual = max(residual, float(np.linalg.norm(r, axis=1).max(initial=0.0)))
    return tension, residual, tau_used


def balance_rest_lengths(
    model: HairModel, gravity: np.ndarray, *, method: str = "robust", prim: str = "", file: str | None = None
) -> BalanceReport:
    """Solve eq. 28 per skeleton and set ``model.rest`` to the natural lengths.

    Raises CelHairError when a spring would need a rest length of zero or less.
    """
    if method not in METHODS:
        raise CelHairError(f"unknown balance method {method!r}", fix=f"use one of {', '.join(METHODS)}")
    g = np.asarray(gravity, dtype=np.float64).reshape(3)
    lengths = model.lengths
    spring_curve = model.node_curve[model.springs[:, 0] // PER_NODE]
    internal = model.kind != WISP
    mass_curve = np.repeat(model.node_curve, PER_NODE)
    # Masses and springs of every skeleton, by one stable sort (no scan per skeleton).
    n_curves = int(model.node_curve.max(initial=-1)) + 1
    mass_order = np.argsort(mass_curve, kind="stable")
    mass_split = np.searchsorted(mass_curve[mass_order], np.arange(1, n_curves))
    inner = np.flatnonzero(internal)
    spring_order = inner[np.argsort(spring_curve[inner], kind="stable")]
    spring_split = np.searchsorted(spring_curve[spring_order], np.arange(1, n_curves))
    skeletons = list(zip(np.split(mass_order, mass_split), np.split(spring_order, spring_split), strict=True))
    if n_curves == 0:
        skeletons = []
    if method == "paper":
        tension, residual, tau = _paper_tensions(model, g, skeletons, prim, file)
    else:
        tension, residual, tau = _robust_tensions(model, g, skeletons, prim, file)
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
        method=method,
        tau=tau,
        compressed_fraction=float((tension[internal] < 0).mean()) if internal.any() else 0.0,
    )
