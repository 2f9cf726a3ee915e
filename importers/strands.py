"""Strands: polylines with per-point attributes, the common form every reader
produces before strands become skeletons.

All strands are concatenated into one ``(P, 3)`` array, ``counts`` gives the
points of each strand, and every per-point attribute (radius, colour, opacity,
spring parameters) is an array whose first axis has length P, so resampling and
clustering treat them all alike without a Python loop per point.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass
class Strands:
    """Concatenated polylines.

    Attributes
    ----------
    points : ndarray (P, 3) float64
        Every strand's points, in source units, strand after strand.
    counts : ndarray (S,) int64
        Points per strand; sums to P. Every strand has at least one point.
    attributes : dict[str, ndarray]
        Per-point values, first axis P: ``"radius"`` (source units),
        ``"color"`` (P, 3), ``"opacity"`` (P,), and for spring chains the
        parameters named in :mod:`celhair.importers.vrm_springs`.
    names : list[str]
        Optional name per strand (spring chains use their root joint's name).
    """

    points: np.ndarray
    counts: np.ndarray
    attributes: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    names: list[str] = dataclasses.field(default_factory=list)

    def __post_init__(self) -> None:
        self.points = np.asarray(self.points, dtype=np.float64).reshape(-1, 3)
        self.counts = np.asarray(self.counts, dtype=np.int64).reshape(-1)
        self.attributes = {k: np.asarray(v, dtype=np.float64) for k, v in self.attributes.items()}

    @property
    def strand_count(self) -> int:
        return int(self.counts.size)

    @property
    def point_count(self) -> int:
        return int(self.points.shape[0])

    @property
    def offsets(self) -> np.ndarray:
        """Index of each strand's first point, plus the total: (S + 1,)."""
        return np.concatenate([[0], np.cumsum(self.counts)]).astype(np.int64)

    def strand_ids(self) -> np.ndarray:
        """The strand index of every point, (P,)."""
        return np.repeat(np.arange(self.strand_count), self.counts)

    def roots(self) -> np.ndarray:
        """First point of every strand, (S, 3)."""
        return self.points[self.offsets[:-1]]

    def tips(self) -> np.ndarray:
        """Last point of every strand, (S, 3)."""
        return self.points[self.offsets[1:] - 1]

    def lengths(self) -> np.ndarray:
        """Polyline length of every strand, (S,)."""
        return np.bincount(self.strand_ids(), weights=segment_lengths(self), minlength=self.strand_count)

    def select(self, strands: np.ndarray) -> Strands:
        """The strands with the given indices, in that order."""
        strands = np.asarray(strands, dtype=np.int64)
        off = self.offsets
        counts = self.counts[strands]
        starts = np.repeat(off[strands], counts)
        within = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
        index = starts + within
        return Strands(
            points=self.points[index],
            counts=counts,
            attributes={k: v[index] for k, v in self.attributes.items()},
            names=[self.names[i] for i in strands] if self.names else [],
        )


def segment_lengths(strands: Strands) -> np.ndarray:
    """Length of the segment ending at each point (0 at every strand's first point), (P,)."""
    d = np.zeros(strands.point_count)
    if strands.point_count > 1:
        d[1:] = np.linalg.norm(np.diff(strands.points, axis=0), axis=1)
    d[strands.offsets[:-1]] = 0.0
    return d
