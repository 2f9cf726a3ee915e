"""A shot's hair simulation: skeleton prims -> mass-spring systems -> time-sampled points.

For every skeleton prim of the stage the authored pose at the first frame is
turned into the mass-spring model (``hair_model``), its rest lengths balanced
against gravity (``balance``), and integrated frame by frame in C++
(``celhair._core.sim``). The rooted nodes follow the prim's own transform (the
head Xform above it), sampled at every frame and interpolated between frames
linearly (the paper) or by cubic Hermite; colliders move the same way. Stage
lengths are converted to metres through ``metersPerUnit`` and back.

The hair starts at its authored pose moving rigidly with the head. A guard stops
the run at the first frame where a prim's state is not finite or its kinetic
energy per kilogram exceeds ``BLOWUP_FACTOR`` times what the head's motion and
gravity could give it; nothing is written then.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
from pxr import Usd, UsdGeom

from celhair import memory
from celhair._core import sim as _core
from celhair.errors import CelHairError
from celhair.procedurals.field import check_skeletons
from celhair.schemas.skeleton import read_prim, skeleton_prims
from celhair.sim.balance import DENSE_BYTES_PER_ENTRY, MEMORY_FIX, BalanceReport, balance_rest_lengths
from celhair.sim.colliders import collider_tracks
from celhair.sim.hair_model import PER_NODE, WISP, HairModel, build_model
from celhair.sim.params import DynamicsParams, read_params
from celhair.xform import uniform_scale

BLOWUP_FACTOR = 100.0
# The guard's stretch limit: no spring within a skeleton may reach this multiple of its rest
# length (the energy limit scales with the root's speed, so it never fires when the head
# itself jumps absurdly far; stretch does).
STRETCH_LIMIT = 10.0


# Peak memory above the process's own, per node, measured on one straight curve of 10,000
# and 30,000 nodes (two-ring springs, 49 springs a node; peak RSS): the model, the C++
# system and a step's scratch held together, and the banded eq. 28 balance (A, A A^T and
# its factor, freed before the system is built) of a skeleton, on top of the model.
RUN_BYTES_PER_NODE = 14_000
MODEL_BYTES_PER_NODE = 8_000
BALANCE_BYTES_PER_NODE = 42_000
SPRINGS_PER_NODE = 49


def memory_bytes(counts: np.ndarray, params: DynamicsParams) -> int:
    """What simulating skeletons of ``counts`` nodes takes at its peak, known before the
    model is built: the run, or the model plus the longest skeleton's balance."""
    counts = np.asarray(counts, dtype=np.int64)
    nodes, longest = int(counts.sum()), int(counts.max(initial=0))
    balance = 0
    if params.balance_rest_lengths and params.balance_method == "paper":
        # The dense SVD: A (3 x 9 masses by 49 springs a node, squared) and its factors.
        balance = 3 * PER_NODE * longest * SPRINGS_PER_NODE * longest * DENSE_BYTES_PER_ENTRY
    elif params.balance_rest_lengths:
        balance = BALANCE_BYTES_PER_NODE * longest
    return max(RUN_BYTES_PER_NODE * nodes, MODEL_BYTES_PER_NODE * nodes + balance)


def up_vector(stage: Usd.Stage) -> np.ndarray:
    return (
        np.array([0.0, 1.0, 0.0])
        if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
        else np.array([0.0, 0.0, 1.0])
    )


def _transform(points: np.ndarray, m: np.ndarray) -> np.ndarray:
    return points @ m[:3, :3] + m[3, :3]


def _untransform(points: np.ndarray, m: np.ndarray) -> np.ndarray:
    return np.linalg.solve(m[:3, :3].T, (points - m[3, :3]).T).T


def make_system(
    model: HairModel, params: DynamicsParams, gravity: np.ndarray, lane_batches: bool = True
) -> _core.System:
    """The C++ system of a model (kinematic masses numbered in mass order).

    ``lane_batches`` steps skeletons of equal topology together, one per SIMD lane (RK4 and
    forces); off, every skeleton runs on its own (the same results, slower).
    """
    channel = np.full(model.mass.size, -1, dtype=np.int32)
    channel[model.kinematic] = np.arange(int(model.kinematic.sum()), dtype=np.int32)
    return _core.System(
        model.mass,
        channel,
        model.main.astype(np.uint8),
        np.ascontiguousarray(model.springs[:, 0], dtype=np.int32),
        np.ascontiguousarray(model.springs[:, 1], dtype=np.int32),
        np.ascontiguousarray(model.stiffness),
        np.ascontiguousarray(model.rest),
        np.ascontiguousarray(model.components, dtype=np.int64),
        tuple(float(g) for g in gravity),
        params.damping,
        params.force_epsilon,
        lane_batches,
    )


@dataclasses.dataclass
class PrimSimulation:
    """One skeleton prim's system and what is needed to map it back to the prim."""

    path: str
    params: DynamicsParams
    model: HairModel
    system: _core.System
    matrices: np.ndarray  # (F, 4, 4) local-to-world at each track frame
    radius: np.ndarray  # (N,) stage units, for the extent
    balance: BalanceReport | None
    x: np.ndarray  # (3, P) metres
    v: np.ndarray  # (3, P) m/s
    energy_limit: float  # J/kg


@dataclasses.dataclass
class SimResult:
    """Simulated main-mass positions per prim, prim-local stage units, at every frame."""

    frames: list[int]
    points: dict[str, np.ndarray]  # path -> (T, N, 3)
    radius: dict[str, np.ndarray]  # path -> (N,)
    balance: dict[str, BalanceReport | None]
    steps: int = 0
    cg_iterations: int = 0
    contacts: int = 0


def _check_distinct_neighbours(sk, file: str | None) -> None:
    """The simulator's own need beyond the field's check: springs run along every
    segment, so neighbouring nodes must not coincide (a zero-length spring has no
    direction). The field itself evaluates such curves."""
    points, offsets = sk.points, sk.offsets
    same = ~np.any(np.abs(np.diff(points, axis=0)) > 0, axis=1) if points.shape[0] > 1 else np.zeros(0, bool)
    same[offsets[1:-1] - 1] = False  # pairs across a curve boundary do not count
    if same.any():
        k = int(np.flatnonzero(same)[0])
        c = int(np.searchsorted(offsets, k, side="right") - 1)
        first = k - int(offsets[c])
        raise CelHairError(
            f"curve {c} has coincident neighbouring nodes ({first} and {first + 1}): a spring between "
            "them would have no direction",
            file=file,
            prim=sk.path,
            fix="remove the duplicate node before simulating",
        )


class Simulation:
    """Set up every skeleton prim of a stage for frames ``first..last``.

    Parameters
    ----------
    stage : the shot.
    first, last : the frame range (time codes); ``first`` is the authored pose.
    overrides : DynamicsParams fields replacing the prims' values (CLI flags).
    file : the shot's file name, for errors.
    threads : C++ threads (0: every CPU the process may use, celhair._core.thread_count()).
    lane_batches : step skeletons of equal topology together, one per SIMD lane (RK4);
        off only to compare against the per-skeleton path.
    """

    def __init__(
        self,
        stage: Usd.Stage,
        first: int,
        last: int,
        *,
        overrides: dict | None = None,
        file: str | None = None,
        threads: int = 0,
        lane_batches: bool = True,
    ) -> None:
        if last < first:
            raise CelHairError(
                f"frame range {first}-{last} is empty", file=file, fix="give --frames A-B with A <= B"
            )
        self.file = file or stage.GetRootLayer().identifier
        self.frames = list(range(first, last + 1))
        self.threads = threads
        self.lane_batches = lane_batches
        self.meters_per_unit = float(UsdGeom.GetStageMetersPerUnit(stage))
        self.up = up_vector(stage)
        self.tcps = float(stage.GetTimeCodesPerSecond())
        track_frames = list(range(first - 1, last + 2))  # one beyond each end for Hermite tangents
        self.times = np.array(track_frames, dtype=np.float64) / self.tcps
        codes = [Usd.TimeCode(f) for f in track_frames]
        caches = [UsdGeom.XformCache(c) for c in codes]
        prims = skeleton_prims(stage)
        if not prims:
            raise CelHairError(
                "has no skeleton prims to simulate",
                file=self.file,
                fix="apply CelHairBlobbyAPI to BasisCurves prims",
            )
        self.colliders = collider_tracks(stage, caches, codes, self.meters_per_unit)
        self.prims = [self._setup(prim, caches, overrides or {}) for prim in prims]

    def _setup(self, prim: Usd.Prim, caches: list[UsdGeom.XformCache], overrides: dict) -> PrimSimulation:
        path = str(prim.GetPath())
        params = read_params(prim, self.file)
        if overrides:
            params = params.replace(**overrides)
            for what, fix in params.problems():
                raise CelHairError(what, file=self.file, prim=path, fix=fix)
        start = 1  # index of the first frame in the track
        sk = read_prim(prim, Usd.TimeCode(self.frames[0]), file=self.file, xform_cache=caches[start])
        check_skeletons(sk, self.file)
        _check_distinct_neighbours(sk, self.file)
        matrices = np.stack([np.array(c.GetLocalToWorldTransform(prim), dtype=np.float64) for c in caches])
        finite = np.isfinite(matrices).reshape(len(caches), -1).all(axis=1)
        if not finite.all():
            code = self.times[int(np.flatnonzero(~finite)[0])] * self.tcps
            raise CelHairError(
                f"the prim's transform (the head it follows) is not finite at frame {code:g}",
                file=self.file,
                prim=path,
                fix="author finite transform values on the prim and its ancestors",
            )
        memory.require(
            memory_bytes(sk.counts, params),
            f"simulating {int(sk.counts.sum()):,} nodes ({int(sk.counts.max(initial=0)):,} in the longest "
            f"skeleton, {params.balance_method} balance)",
            file=self.file,
            prim=path,
            fix=MEMORY_FIX,
        )
        mpu = self.meters_per_unit
        m0 = matrices[start]
        scale = uniform_scale(m0) * mpu
        gravity = -params.gravity * self.up
        model = build_model(
            _transform(sk.points, m0) * mpu,
            sk.counts,
            sk.radius * scale,
            params,
            self.up,
            wisp_reach=params.wisp_reach * scale,
        )
        report = None
        if params.balance_rest_lengths:
            report = balance_rest_lengths(
                model, gravity, method=params.balance_method, prim=path, file=self.file
            )
        system = make_system(model, params, gravity, self.lane_batches)
        # Every mass in prim-local stage units, moved rigidly by each track frame's matrix.
        local = _untransform(model.positions / mpu, m0)
        kin = model.kinematic
        track = np.stack([_transform(local[kin], m) * mpu for m in matrices])  # (F, K, 3)
        interp = params.root_interpolation
        system.set_root_track(self.times, np.ascontiguousarray(track.reshape(len(matrices), -1)), interp)
        if params.collisions and not self.colliders.empty:
            system.set_collider_track(
                self.times,
                np.ascontiguousarray(self.colliders.spheres),
                np.ascontiguousarray(self.colliders.capsules),
                interp,
            )
        x = np.ascontiguousarray(model.positions.T)
        # Start moving rigidly with the head: the root interpolant's velocity at the first frame.
        ahead = _transform(local, matrices[start + 1]) * mpu
        if interp == "linear":
            velocity = (ahead - model.positions) / (self.times[start + 1] - self.times[start])
        else:
            behind = _transform(local, matrices[start - 1]) * mpu
            velocity = (ahead - behind) / (self.times[start + 1] - self.times[start - 1])
        v = np.ascontiguousarray(velocity.T)
        root_speed = float(
            np.abs(np.diff(track, axis=0)).max(initial=0.0) / np.diff(self.times).min()
        ) * np.sqrt(3)
        size = float(np.ptp(model.positions, axis=0).max(initial=0.0))
        energy_limit = BLOWUP_FACTOR * (0.5 * root_speed**2 + params.gravity * size + 0.5)
        return PrimSimulation(
            path, params, model, system, matrices, sk.radius.copy(), report, x, v, energy_limit
        )

    def _check(self, ps: PrimSimulation, frame: int) -> None:
        """The guard: stop on a non-finite state or an energy blow-up."""
        if not (np.isfinite(ps.x).all() and np.isfinite(ps.v).all()):
            raise CelHairError(
                f"the simulation blew up at frame {frame} (positions not finite)",
                file=self.file,
                prim=ps.path,
                fix="use celhair:dynamics:integrator = implicitEuler, a smaller timeStep, or softer springs",
            )
        free = ~ps.model.kinematic
        m = ps.model.mass[free]
        per_kg = 0.5 * float((m * (ps.v[:, free] ** 2).sum(axis=0)).sum() / m.sum()) if m.size else 0.0
        if per_kg > ps.energy_limit:
            raise CelHairError(
                f"the simulation blew up at frame {frame} (kinetic energy {per_kg:.3g} J/kg, limit "
                f"{ps.energy_limit:.3g})",
                file=self.file,
                prim=ps.path,
                fix="use celhair:dynamics:integrator = implicitEuler, a smaller timeStep, or softer springs",
            )
        # After the energy check: a numerical blow-up is named as one; this catches what the
        # energy limit, scaled by the root's speed, lets through (a head jumping far).
        internal = ps.model.kind != WISP
        i, j = ps.model.springs[internal, 0], ps.model.springs[internal, 1]
        stretch = np.linalg.norm(ps.x[:, j] - ps.x[:, i], axis=0) / np.maximum(ps.model.rest[internal], 1e-12)
        if stretch.size and stretch.max() > STRETCH_LIMIT:
            head = (
                float(np.abs(np.diff(ps.matrices[:, 3, :3], axis=0)).max(initial=0.0)) * self.meters_per_unit
            )
            raise CelHairError(
                f"strands stretched to {stretch.max():.3g} times their rest length at frame {frame} (the "
                f"limit is {STRETCH_LIMIT:g}; the head moves up to {head:.3g} m between frames)",
                file=self.file,
                prim=ps.path,
                fix="check the head's animation for jumps, or soften the motion",
            )

    def main_points(self, ps: PrimSimulation, track_index: int) -> np.ndarray:
        """Main masses in prim-local stage units at a track frame, (N, 3)."""
        world = ps.x[:, ps.model.main].T / self.meters_per_unit
        return _untransform(world, ps.matrices[track_index])

    def run(self, progress: Callable[[int], None] | None = None) -> SimResult:
        """Integrate all frames; ``progress(n)`` is called after each prim-frame."""
        T = len(self.frames)
        result = SimResult(
            frames=self.frames,
            points={ps.path: np.empty((T, ps.model.node_count, 3)) for ps in self.prims},
            radius={ps.path: ps.radius for ps in self.prims},
            balance={ps.path: ps.balance for ps in self.prims},
        )
        for ps in self.prims:
            result.points[ps.path][0] = self.main_points(ps, 1)
        for k in range(1, T):
            t0, t1 = self.frames[k - 1] / self.tcps, self.frames[k] / self.tcps
            for ps in self.prims:
                stats = ps.system.advance(
                    ps.x,
                    ps.v,
                    t0,
                    t1,
                    ps.params.dt,
                    ps.params.integrator,
                    ps.params.cg_tolerance,
                    ps.params.cg_max_iterations,
                    self.threads,
                )
                result.steps += stats["steps"]
                result.cg_iterations += stats["cg_iterations"]
                result.contacts += stats["contacts"]
                self._check(ps, self.frames[k])
                result.points[ps.path][k] = self.main_points(ps, k + 1)
                if progress:
                    progress(1)
        return result
