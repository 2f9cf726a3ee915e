"""The paper's mass-spring hair model (section 8.1, figure 9), built from skeletons.

Per skeleton node: one main mass at the node and 8 auxiliary masses on a circle of
the node's blobby radius in the plane normal to the curve's tangent (ring frames
carried along the curve by projection, so aux mass ``a`` of one node faces aux
mass ``a`` of the next). Mass ``9 n`` is node ``n``'s main mass, ``9 n + 1 + a``
its aux mass ``a``. Springs, by kind (``SPRING_KINDS`` order):

====================  ================================================  =========
kind                  joins                                             per node
====================  ================================================  =========
mainAux               main and each aux mass of the same node           8
auxRing               neighbouring aux masses of the same node          8
mainMain              main masses of neighbouring nodes                 1
mainAuxNeighbor       main of one node and the aux of the next, both    16
auxNeighbor           corresponding aux masses of neighbouring nodes    8
twoRing               corresponding aux masses of nodes two apart       8
wisp (optional)       main masses of nearby skeletons, same node index  -
====================  ================================================  =========

All in SI units (world metres, kilograms). Each node's mass is shared equally by
its 9 masses. The first ``rooted_nodes`` nodes of every skeleton are kinematic.
Springs between two kinematic masses are dropped: they can do nothing.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from celhair._core import sim as _core
from celhair.sim.params import SPRING_KINDS, DynamicsParams

AUX = 8
PER_NODE = AUX + 1
WISP = len(SPRING_KINDS)  # the kind index of wisp springs
KIND_NAMES = (*SPRING_KINDS, "wisp")


@dataclasses.dataclass
class HairModel:
    """Masses and springs of one skeleton prim, SI units, world space.

    Attributes
    ----------
    positions : (P, 3) masses at the authored pose.
    mass : (P,) kg.
    kinematic : (P,) bool, masses that follow the head.
    main : (P,) bool, main masses (one per node, ``9 n``).
    springs : (S, 2) int mass indices.
    kind : (S,) int index into ``KIND_NAMES``.
    stiffness : (S,) N/m.
    rest : (S,) m; the authored lengths until balanced.
    node_curve : (N,) curve of each node; ``node_index`` (N,) its index on the curve.
    components : (C + 1,) mass offsets of independent components (one per skeleton,
        one for the whole prim when wisp springs join its skeletons).
    """

    positions: np.ndarray
    mass: np.ndarray
    kinematic: np.ndarray
    main: np.ndarray
    springs: np.ndarray
    kind: np.ndarray
    stiffness: np.ndarray
    rest: np.ndarray
    node_curve: np.ndarray
    node_index: np.ndarray
    components: np.ndarray

    @property
    def lengths(self) -> np.ndarray:
        """Spring lengths at ``positions``, (S,)."""
        d = self.positions[self.springs[:, 1]] - self.positions[self.springs[:, 0]]
        return np.linalg.norm(d, axis=1)

    @property
    def node_count(self) -> int:
        return int(self.node_curve.size)


def ring_frames(
    points: np.ndarray, counts: np.ndarray, up: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit tangent, normal and binormal at every node, (N, 3) each.

    Tangents are central differences (one-sided at the ends); the normal is carried
    from node to node by projection onto the next normal plane, so the rings of
    neighbouring nodes stay aligned (the recurrence runs in C++: ring_normals).
    """
    counts = np.asarray(counts, dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(counts)])
    n = points.shape[0]
    curve = np.repeat(np.arange(counts.size), counts)
    local = np.arange(n) - offsets[curve]
    nxt = np.where(local < counts[curve] - 1, np.arange(n) + 1, np.arange(n))
    prv = np.where(local > 0, np.arange(n) - 1, np.arange(n))
    tangent = points[nxt] - points[prv]
    length = np.linalg.norm(tangent, axis=1, keepdims=True)
    tangent = np.where(length > 0, tangent / np.where(length > 0, length, 1.0), up)
    # First node of each curve: any direction normal to the tangent; carried from there
    # in C++ (a sequential recurrence along each curve).
    first = offsets[:-1][counts > 0]
    ref = np.where(np.abs(tangent[first] @ up)[:, None] < 0.9, up, np.array([1.0, 0.0, 0.0]))
    start = np.zeros((counts.size, 3))
    start[counts > 0] = np.cross(tangent[first], ref)
    normal = _core.ring_normals(
        np.ascontiguousarray(tangent), counts, start, tuple(float(u) for u in np.reshape(up, 3))
    )
    binormal = np.cross(tangent, normal)
    return tangent, normal, binormal


def _pairs(a: np.ndarray, b: np.ndarray, kind: int) -> tuple[np.ndarray, np.ndarray]:
    return np.stack([a, b], axis=1), np.full(a.size, kind, dtype=np.int64)


def build_model(
    points: np.ndarray,
    counts: np.ndarray,
    radius: np.ndarray,
    params: DynamicsParams,
    up: np.ndarray,
    wisp_reach: float = 0.0,
) -> HairModel:
    """The masses and springs of skeletons given in world metres.

    Parameters
    ----------
    points : (N, 3) node positions, world metres.
    counts : (C,) nodes per skeleton.
    radius : (N,) blobby radius in metres (the aux circle).
    params : spring constants, mass, rooted nodes, switches.
    up : (3,) unit up vector (the ring frame's fallback reference).
    wisp_reach : metres; nodes of different skeletons closer than this get wisp
        springs when ``params.wisp_stiffness`` > 0.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    counts = np.asarray(counts, dtype=np.int64).reshape(-1)
    radius = np.asarray(radius, dtype=np.float64).reshape(-1)
    n = points.shape[0]
    offsets = np.concatenate([[0], np.cumsum(counts)])
    curve = np.repeat(np.arange(counts.size), counts)
    local = np.arange(n) - offsets[curve]
    remaining = counts[curve] - 1 - local  # nodes after this one on its curve

    _, normal, binormal = ring_frames(points, counts, up)
    theta = 2.0 * np.pi * np.arange(AUX) / AUX
    ring = (
        np.cos(theta)[None, :, None] * normal[:, None, :]
        + np.sin(theta)[None, :, None] * binormal[:, None, :]
    )
    positions = np.empty((n, PER_NODE, 3))
    positions[:, 0] = points
    positions[:, 1:] = points[:, None, :] + radius[:, None, None] * ring
    positions = positions.reshape(-1, 3)

    node = np.arange(n)
    main_of = PER_NODE * node
    aux_of = PER_NODE * node[:, None] + 1 + np.arange(AUX)[None, :]  # (N, 8)
    pieces = []
    # same node
    pieces.append(_pairs(np.repeat(main_of, AUX), aux_of.reshape(-1), 0))
    pieces.append(_pairs(aux_of.reshape(-1), np.roll(aux_of, -1, axis=1).reshape(-1), 1))
    # neighbouring nodes
    a = node[remaining >= 1]
    pieces.append(_pairs(main_of[a], main_of[a + 1], 2))
    pieces.append(_pairs(np.repeat(main_of[a], AUX), aux_of[a + 1].reshape(-1), 3))
    pieces.append(_pairs(aux_of[a].reshape(-1), np.repeat(main_of[a + 1], AUX), 3))
    pieces.append(_pairs(aux_of[a].reshape(-1), aux_of[a + 1].reshape(-1), 4))
    if params.two_ring_springs:
        b = node[remaining >= 2]
        pieces.append(_pairs(aux_of[b].reshape(-1), aux_of[b + 2].reshape(-1), 5))
    wisp_weight = np.zeros(0)
    if params.wisp_stiffness > 0 and wisp_reach > 0 and counts.size > 1:
        i, j = _wisp_pairs(points, curve, local, wisp_reach)
        pieces.append(_pairs(main_of[i], main_of[j], WISP))
        # full strength at the root, fading to zero at the tip
        span = np.maximum(counts[curve[i]] - 1, 1)
        wisp_weight = 1.0 - local[i] / span
    springs = np.concatenate([p[0] for p in pieces]).astype(np.int64)
    kind = np.concatenate([p[1] for p in pieces])
    k_of_kind = np.array([params.stiffness[name] for name in SPRING_KINDS] + [params.wisp_stiffness])
    stiffness = k_of_kind[kind]
    if wisp_weight.size:
        stiffness[kind == WISP] *= wisp_weight

    kinematic = np.repeat(local < params.rooted_nodes, PER_NODE)
    keep = ~(kinematic[springs[:, 0]] & kinematic[springs[:, 1]]) & (stiffness > 0)
    springs, kind, stiffness = springs[keep], kind[keep], stiffness[keep]
    main = np.zeros(n * PER_NODE, dtype=bool)
    main[main_of] = True
    mass = np.full(n * PER_NODE, params.mass_per_node / PER_NODE)
    if (kind == WISP).any():
        components = np.array([0, n * PER_NODE], dtype=np.int64)
    else:
        components = PER_NODE * offsets
    model = HairModel(
        positions=positions,
        mass=mass,
        kinematic=kinematic,
        main=main,
        springs=springs,
        kind=kind,
        stiffness=stiffness,
        rest=np.zeros(springs.shape[0]),
        node_curve=curve,
        node_index=local,
        components=components.astype(np.int64),
    )
    model.rest = model.lengths
    return model


def _wisp_pairs(
    points: np.ndarray, curve: np.ndarray, local: np.ndarray, reach: float
) -> tuple[np.ndarray, np.ndarray]:
    """Node pairs (i < j) with the same node index on different skeletons, closer than reach."""
    out_i, out_j = [], []
    for k in np.unique(local):  # one small all-pairs distance matrix per node index
        idx = np.flatnonzero(local == k)
        d = np.linalg.norm(points[idx, None, :] - points[None, idx, :], axis=2)
        ii, jj = np.nonzero(np.triu(d < reach, 1))
        ok = curve[idx[ii]] != curve[idx[jj]]
        out_i.append(idx[ii[ok]])
        out_j.append(idx[jj[ok]])
    return np.concatenate(out_i), np.concatenate(out_j)
