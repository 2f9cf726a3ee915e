"""Gathering dense strand hair into wisps.

Cel-look hair is a few dozen thick wisps, not 10,000 strands. Strands are
clustered by k-means on (root position, scaled root-to-tip direction): the
direction is a unit vector multiplied by the RMS spread of the roots, so where
a strand grows from and where it points weigh alike. Initialisation is
k-means++ from ``numpy.random.default_rng(seed)``, so a seed gives the same
wisps every time. Each wisp keeps ``per_wisp`` representative strands: the
member nearest the cluster centre, then, by farthest-point sampling of roots,
the members that cover the wisp's root area best. Representatives are real
strands, never averages.
"""

from __future__ import annotations

import numpy as np

from celhair.errors import CelHairError
from celhair.importers.strands import Strands

MAX_ITERATIONS = 100


def strand_features(strands: Strands) -> np.ndarray:
    """(S, 6) clustering features: root, and unit root-to-tip direction x root spread."""
    roots, tips = strands.roots(), strands.tips()
    direction = tips - roots
    norm = np.linalg.norm(direction, axis=1, keepdims=True)
    direction = np.divide(direction, norm, out=np.zeros_like(direction), where=norm > 0)
    spread = float(np.sqrt(((roots - roots.mean(axis=0)) ** 2).sum(axis=1).mean()))
    return np.hstack([roots, direction * (spread if spread > 0 else 1.0)])


def _sq_distances(x: np.ndarray, centres: np.ndarray) -> np.ndarray:
    d2 = (
        np.einsum("ij,ij->i", x, x)[:, None]
        - 2.0 * x @ centres.T
        + np.einsum("ij,ij->i", centres, centres)[None]
    )
    return np.maximum(d2, 0.0)


def kmeans(x: np.ndarray, k: int, seed: int = 0) -> np.ndarray:
    """Cluster label (S,) of every row of x into k clusters, deterministic for a seed."""
    n = x.shape[0]
    rng = np.random.default_rng(seed)
    centres = np.empty((k, x.shape[1]))
    centres[0] = x[rng.integers(n)]
    closest = _sq_distances(x, centres[:1])[:, 0]
    for c in range(1, k):  # k-means++: next centre drawn in proportion to squared distance
        total = closest.sum()
        pick = rng.choice(n, p=closest / total) if total > 0 else rng.integers(n)
        centres[c] = x[pick]
        closest = np.minimum(closest, _sq_distances(x, centres[c : c + 1])[:, 0])
    labels = np.full(n, -1)
    for _ in range(MAX_ITERATIONS):
        d2 = _sq_distances(x, centres)
        new = d2.argmin(axis=1)
        if np.array_equal(new, labels):
            break
        labels = new
        sizes = np.bincount(labels, minlength=k)
        sums = np.zeros_like(centres)
        np.add.at(sums, labels, x)
        empty = sizes == 0
        centres[~empty] = sums[~empty] / sizes[~empty, None]
        if empty.any():  # an empty cluster restarts at the points farthest from their centres
            far = np.argsort(-d2[np.arange(n), labels], kind="stable")[: int(empty.sum())]
            centres[empty] = x[far]
    return labels


def representatives(roots: np.ndarray, features: np.ndarray, count: int) -> np.ndarray:
    """Indices of ``count`` members: the one nearest the features' mean, then
    farthest-point samples of the roots."""
    if roots.shape[0] <= count:
        return np.arange(roots.shape[0])
    chosen = [int(_sq_distances(features, features.mean(axis=0, keepdims=True))[:, 0].argmin())]
    nearest = ((roots - roots[chosen[0]]) ** 2).sum(axis=1)
    for _ in range(count - 1):
        nxt = int(nearest.argmax())
        chosen.append(nxt)
        nearest = np.minimum(nearest, ((roots - roots[nxt]) ** 2).sum(axis=1))
    return np.array(chosen)


def gather_wisps(strands: Strands, wisps: int, per_wisp: int = 7, seed: int = 0) -> list[Strands]:
    """Cluster strands into ``wisps`` groups and keep ``per_wisp`` representatives of each."""
    if wisps < 1:
        raise CelHairError(f"--wisps {wisps} is too few", fix="ask for at least one wisp")
    if per_wisp < 1:
        raise CelHairError(f"--per-wisp {per_wisp} is too few", fix="keep at least one strand per wisp")
    if wisps > strands.strand_count:
        raise CelHairError(
            f"--wisps {wisps} but the file has only {strands.strand_count} strands",
            fix="ask for at most as many wisps as strands",
        )
    features = strand_features(strands)
    labels = kmeans(features, wisps, seed)
    roots = strands.roots()
    out = []
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(wisps + 1))
    for c in range(wisps):
        members = order[bounds[c] : bounds[c + 1]]
        if members.size == 0:
            continue
        picked = members[representatives(roots[members], features[members], per_wisp)]
        out.append(strands.select(picked))
    return out
