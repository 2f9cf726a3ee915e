"""Strands to skeleton nodes: arc-length resampling to N nodes, or adaptive
simplification to a distance tolerance. Both run over every strand at once
(numpy over the concatenated points), never per point in Python.

- :func:`resample_count`: N nodes per strand at equal arc-length steps, root and
  tip kept; per-point attributes are interpolated linearly with the positions.
  The polyline through the nodes is a chord approximation, so its length is at
  most the strand's: a circle of n chords keeps sin(pi/n) / (pi/n) of its
  length, so 13 or more nodes per full turn of a curl keep it within 1 %.
- :func:`resample_tolerance`: keeps a subset of the strand's own points,
  refining every span whose farthest point lies more than the tolerance from the
  span's chord (Douglas-Peucker, every span of every strand in one step per
  refinement level), so every source point stays within the tolerance of the
  skeleton polyline.
"""

from __future__ import annotations

import numpy as np

from celhair.errors import CelHairError
from celhair.importers.strands import Strands, segment_lengths


def _need_two_points(strands: Strands) -> None:
    if strands.strand_count and int(strands.counts.min()) < 2:
        raise CelHairError("strands of fewer than 2 points cannot be resampled", fix="drop them first")


def resample_count(strands: Strands, nodes: int) -> Strands:
    """Every strand resampled to ``nodes`` points evenly spaced by arc length."""
    if nodes < 2:
        raise CelHairError(f"--nodes {nodes} is too few", fix="ask for at least 2 nodes per skeleton")
    _need_two_points(strands)
    off = strands.offsets
    seg = segment_lengths(strands)
    cum = np.cumsum(seg)  # global and non-decreasing: each strand starts with a 0-length step
    start, end = cum[off[:-1]], cum[off[1:] - 1]
    fraction = np.linspace(0.0, 1.0, nodes)
    targets = (start[:, None] + (end - start)[:, None] * fraction[None, :]).reshape(-1)
    lo = np.repeat(off[:-1], nodes)
    hi = np.repeat(off[1:] - 2, nodes)
    index = np.clip(np.searchsorted(cum, targets, side="right") - 1, lo, hi)
    step = seg[index + 1]
    t = np.divide(targets - cum[index], step, out=np.zeros_like(targets), where=step > 0)
    t = np.clip(t, 0.0, 1.0)

    def lerp(values: np.ndarray) -> np.ndarray:
        tt = t.reshape((-1,) + (1,) * (values.ndim - 1))
        return (1.0 - tt) * values[index] + tt * values[index + 1]

    return Strands(
        points=lerp(strands.points),
        counts=np.full(strands.strand_count, nodes),
        attributes={k: lerp(v) for k, v in strands.attributes.items()},
        names=list(strands.names),
    )


def _distance_to_chord(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    denom = np.einsum("ij,ij->i", ab, ab)
    t = np.divide(np.einsum("ij,ij->i", p - a, ab), denom, out=np.zeros(len(p)), where=denom > 0)
    closest = a + np.clip(t, 0.0, 1.0)[:, None] * ab
    return np.linalg.norm(p - closest, axis=1)


def resample_tolerance(strands: Strands, tolerance: float) -> Strands:
    """The fewest of each strand's points (root and tip always) such that every
    point lies within ``tolerance`` of the polyline through the kept ones."""
    if not np.isfinite(tolerance) or tolerance <= 0:
        raise CelHairError(
            f"--tolerance {tolerance} is not a positive distance", fix="pass a tolerance above 0"
        )
    _need_two_points(strands)
    off = strands.offsets
    n = strands.point_count
    keep = np.zeros(n, dtype=bool)
    keep[off[:-1]] = True
    keep[off[1:] - 1] = True
    everything = np.arange(n)
    while True:
        kept = np.flatnonzero(keep)
        a = kept[np.searchsorted(kept, everything, side="right") - 1]
        b = kept[np.minimum(np.searchsorted(kept, everything, side="left"), kept.size - 1)]
        d = _distance_to_chord(strands.points, strands.points[a], strands.points[b])
        d[keep] = 0.0
        over = d > tolerance
        if not over.any():
            break
        span = np.searchsorted(kept, a)  # span number = rank of its start among kept points
        worst = np.zeros(kept.size)
        np.maximum.at(worst, span, d)
        candidates = np.flatnonzero(over & (d == worst[span]))
        _, first = np.unique(span[candidates], return_index=True)
        keep[candidates[first]] = True
    index = np.flatnonzero(keep)
    counts = np.bincount(strands.strand_ids()[index], minlength=strands.strand_count)
    return Strands(
        points=strands.points[index],
        counts=counts,
        attributes={k: v[index] for k, v in strands.attributes.items()},
        names=list(strands.names),
    )
