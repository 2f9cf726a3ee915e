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
    The same least-norm solution, t = A^T (A A^T + mu I)^-1 b, from a banded
    Cholesky factorisation of A A^T (in node order, or reordered by reverse
    Cuthill-McKee where not, a chain's is banded with a bandwidth independent of its
    length: memory and time linear in the nodes), with mu = (tau sigma_max)^2. tau
    climbs the ladder TAU_LADDER from 0 (the exact pseudo-inverse, with iterative
    refinement) until every rest length stays at least REST_FLOOR of its authored
    length. A nearly singular system (the side tail without two-ring springs:
    condition 3e7) otherwise needs tensions 40,000 times a mass's weight and
    negative rest lengths; damping its weakest modes trades them for a small
    residual force, reported, under which the pose settles slightly instead of
    the run failing.

A pose that needs a rest length <= 0 (paper) or below the floor at every tau
(robust) cannot be balanced by springs and is rejected with the skeleton named.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from threadpoolctl import threadpool_limits

from celhair import memory
from celhair.errors import CelHairError
from celhair.sim.hair_model import KIND_NAMES, PER_NODE, WISP, HairModel

RCOND = 1e-12  # singular values below this fraction of the largest are treated as zero
METHODS = ("robust", "paper")
TAU_LADDER = (0.0, 1e-6, 1e-5, 3e-5, 1e-4, 3e-4, 1e-3, 1e-2, 1e-1)
REFINEMENTS = 2
# tau = 0 on a semidefinite A A^T (a straight chain: round-off makes a zero pivot negative,
# where SuperLU's LU went on): shift the diagonal by this fraction of sigma_max^2; the
# refinements (iterated Tikhonov) then restore the least-norm solution.
SEMIDEFINITE_SHIFT = 1e-14
REST_FLOOR = 0.5  # robust: a spring may shorten to half its authored length to carry the weight
BANDWIDTH_PER_NODE = 3 * PER_NODE * 3  # rows of A A^T a chain in node order couples: three nodes
DENSE_BYTES_PER_ENTRY = 8 * 4  # A, U, V^T and the SVD's workspace, float64
MEMORY_FIX = "split the skeleton into shorter curves, or set celhair:dynamics:balanceRestLengths = false"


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
    """The same A (as a sparse CSC matrix) and b as :func:`_skeleton_system`, built
    without a dense array: a column per spring holding the three direction components at
    each free end, written straight in column order (no COO sort)."""
    from scipy import sparse

    free = masses[~model.kinematic[masses]]
    row = np.full(model.positions.shape[0], -1)
    row[free] = np.arange(free.size)
    i, j = model.springs[springs, 0], model.springs[springs, 1]
    d = model.positions[j] - model.positions[i]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ends = np.stack([row[i], row[j]], axis=1)  # (S, 2) rows of the two ends, -1 where kinematic
    rows = (3 * ends[:, :, None] + np.arange(3)).reshape(-1, 6)
    values = np.concatenate([d, -d], axis=1)  # d_s,p points from p to the other end
    present = np.repeat(ends >= 0, 3, axis=1)
    indptr = np.concatenate([[0], np.cumsum(present.sum(axis=1))])
    A = sparse.csc_matrix(
        (values[present], rows[present].astype(np.int32), indptr), shape=(3 * free.size, springs.size)
    )
    b = -np.repeat(model.mass[free], 3) * np.tile(g, free.size)
    return A, b


class BandedNormalEquations:
    """A A^T of one skeleton as a banded symmetric matrix, for t = A^T (A A^T + mu I)^-1 b.

    A chain couples each mass only with masses a few nodes away, so in node order (or
    after a reverse Cuthill-McKee ordering) A A^T is banded with a bandwidth set by the
    springs per node, not the skeleton's length: its banded Cholesky factor takes memory
    and time linear in the nodes, with a size known before it is allocated (SuperLU's
    general sparse LU it replaces was 3 to 4 times slower on a chain of 10,000 to
    100,000 nodes). Built once per skeleton; each tau is one factorisation.
    """

    def __init__(self, A, what: str = "the banded balance (eq. 28)"):
        from scipy import sparse
        from scipy.sparse.csgraph import reverse_cuthill_mckee

        self.A = A
        self.rows, self.bandwidth, self.order = A.shape[0], 0, np.arange(A.shape[0])
        self._work = None
        # A A^T as CSR (8-byte value, 4-byte index): at most the squares of A's column counts.
        column_counts = A.getnnz(axis=0).astype(np.int64)
        memory.require(12 * int((column_counts**2).sum()), f"{what} (A A^T)", fix=MEMORY_FIX)
        normal = (A @ A.T).tocsr()
        # Gershgorin: the largest absolute row sum bounds sigma_max^2 (no copy of A A^T).
        starts = normal.indptr[:-1][np.diff(normal.indptr) > 0]  # rows with entries, ascending
        self.sigma_max2 = float(np.add.reduceat(np.abs(normal.data), starts).max()) if normal.nnz else 1.0
        upper = sparse.triu(normal).tocoo()
        self.bandwidth = int((upper.col - upper.row).max(initial=0))
        if self.bandwidth > BANDWIDTH_PER_NODE:  # masses not in chain order: reorder them
            order = reverse_cuthill_mckee(normal, symmetric_mode=True)
            reordered = sparse.triu(normal[order][:, order]).tocoo()
            if int((reordered.col - reordered.row).max(initial=0)) < self.bandwidth:
                self.order, upper = order, reordered
                self.bandwidth = int((upper.col - upper.row).max(initial=0))
        del normal
        memory.require(self.factor_bytes(), f"{what} (its banded factorisation)", fix=MEMORY_FIX)
        self.bands = np.zeros((self.bandwidth + 1, self.rows), order="F")  # LAPACK's layout: no copies
        self.bands[self.bandwidth + upper.row - upper.col, upper.col] = upper.data  # LAPACK upper storage

    def factor_bytes(self) -> int:
        """Memory of the bands and their regularised copy, factored in place (float64)."""
        return 2 * 8 * (self.bandwidth + 1) * self.rows

    def solve(self, b: np.ndarray, tau: float) -> np.ndarray:
        """t = A^T (A A^T + mu I)^-1 b with mu = (tau sigma_max)^2; tau = 0 is the exact
        least-norm solution, refined against round-off (the normal equations alone square
        the condition number). Raises LinAlgError where the matrix is not positive definite."""
        from scipy.linalg import cho_solve_banded, cholesky_banded

        if self._work is None:  # one copy for every tau: factored in place, allocated once
            self._work = np.empty_like(self.bands, order="F")
        shifts = (tau * tau,) if tau > 0.0 else (0.0, SEMIDEFINITE_SHIFT)
        for attempt, shift in enumerate(shifts):
            np.copyto(self._work, self.bands)
            self._work[self.bandwidth] += shift * self.sigma_max2
            try:
                with threadpool_limits(limits=1, user_api="blas"):  # spinning BLAS threads: 100x slower
                    factor = (
                        cholesky_banded(self._work, lower=False, overwrite_ab=True, check_finite=False),
                        False,
                    )
                break
            except np.linalg.LinAlgError:
                if attempt == len(shifts) - 1:
                    raise
        inverse = np.argsort(self.order)

        def normal_solve(rhs):
            return cho_solve_banded(factor, rhs[self.order], check_finite=False)[inverse]

        t = self.A.T @ normal_solve(b)
        if tau == 0.0:
            for _ in range(REFINEMENTS):
                t += self.A.T @ normal_solve(b - self.A @ t)
        return t


def dense_balance_bytes(model: HairModel) -> int:
    """Memory the paper's dense SVD needs for the largest skeleton."""
    counts = np.bincount(model.node_curve, minlength=1).astype(np.int64) * PER_NODE
    springs = np.bincount(model.node_curve[model.springs[:, 0] // PER_NODE], minlength=counts.size)
    return int((3 * counts * springs.astype(np.int64)).max(initial=0)) * DENSE_BYTES_PER_ENTRY


def _paper_tensions(model, g, skeletons, prim, file):
    memory.require(
        dense_balance_bytes(model),
        "the paper's dense balance (eq. 28, SVD pseudo-inverse) of the longest skeleton",
        file=file,
        prim=prim,
        fix="use the default robust balance (banded), or split the skeleton",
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


def _first_accepted_rung(normal: BandedNormalEquations, b: np.ndarray, accept) -> tuple[np.ndarray, float]:
    """Tensions at the first tau of TAU_LADDER whose solution ``accept`` takes (else at the
    last tau), and that tau.

    tau = 0 is tried first (most skeletons balance exactly); past it the ladder is bisected,
    since more regularisation only shrinks the tensions: about four factorisations where
    climbing rung by rung took up to nine (a long straight chain needs the last rung). A
    rung whose matrix is not positive definite counts as not accepted.
    """

    def solve(rung: int) -> np.ndarray | None:
        try:
            return normal.solve(b, TAU_LADDER[rung])
        except np.linalg.LinAlgError:  # not positive definite at this tau: regularise more
            return None

    exact = solve(0)
    if exact is not None and accept(exact):
        return exact, 0.0
    last = len(TAU_LADDER) - 1
    lo, hi, found = 1, last, None
    while lo <= hi:
        mid = (lo + hi) // 2
        t = solve(mid)
        if t is not None and accept(t):
            found, hi = (mid, t), mid - 1
        else:
            lo = mid + 1
    if found is None:  # no rung holds every spring above the floor: the last one's, for the checks
        t = solve(last)
        found = (last, t if t is not None else np.full(normal.A.shape[1], np.nan))
    return found[1], TAU_LADDER[found[0]]


def _robust_tensions(model, g, skeletons, prim, file):
    lengths, k = model.lengths, np.where(model.stiffness > 0, model.stiffness, 1.0)
    tension = np.zeros(model.springs.shape[0])
    residual, tau_used = 0.0, 0.0
    for masses, springs in skeletons:
        A, b = _sparse_system(model, g, masses, springs)
        if A.shape[0] == 0 or A.shape[1] == 0:
            continue
        what = f"balancing gravity (eq. 28) for a skeleton of {masses.size // PER_NODE} nodes"
        try:
            normal = BandedNormalEquations(A, what)

            def accept(t, springs=springs):
                rest = lengths[springs] - t / k[springs]
                return bool(np.isfinite(t).all() and (rest >= REST_FLOOR * lengths[springs]).all())

            t, tau = _first_accepted_rung(normal, b, accept)
        except CelHairError as exc:  # refused before allocating
            raise exc.located(file=file, prim=prim) from None
        except MemoryError:
            raise CelHairError(
                f"{what} ran out of memory ({memory.limit_bytes() / memory.GIB:.3g} GiB available)",
                file=file,
                prim=prim,
                fix=MEMORY_FIX,
            ) from None
        del normal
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


def skeleton_parts(model: HairModel) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each skeleton's masses and its internal (non-wisp) springs, as ascending index
    arrays: the parts of one eq. 28 system. One stable sort, no scan per skeleton."""
    n_curves = int(model.node_curve.max(initial=-1)) + 1
    if n_curves == 0:
        return []
    spring_curve = model.node_curve[model.springs[:, 0] // PER_NODE]
    mass_curve = np.repeat(model.node_curve, PER_NODE)
    mass_order = np.argsort(mass_curve, kind="stable")
    mass_split = np.searchsorted(mass_curve[mass_order], np.arange(1, n_curves))
    inner = np.flatnonzero(model.kind != WISP)
    spring_order = inner[np.argsort(spring_curve[inner], kind="stable")]
    spring_split = np.searchsorted(spring_curve[spring_order], np.arange(1, n_curves))
    return list(zip(np.split(mass_order, mass_split), np.split(spring_order, spring_split), strict=True))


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
    skeletons = skeleton_parts(model)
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
