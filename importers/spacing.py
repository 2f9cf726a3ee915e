"""Default node radius from strand spacing, so the imported skeletons close into
one surface.

Model: parallel skeletons a distance d apart, weight w, threshold T, with the
paper's kernel f (eq. 10: 1 - 3x^2 for x <= 1/3, 1.5 (1 - x)^2 for x <= 1).
The widest gaps are midway between two neighbours (field 2 w f(d / 2r)) and at
the centre of a square of four (field 4 w f(d / (sqrt(2) r))). celhair picks
the smallest r that gives both at least MARGIN * T = 1.5 T; for w = 1, T = 0.5
that is r = 1.094 d (the square binds), for w = 2 it is r = 0.943 d.

d is measured, not assumed: each strand is sampled at 5 arc-length fractions
(root, quarter, middle, three quarters, tip); at each fraction d is the median,
over strands, of the distance to the nearest other strand (exact up to 512
strands, from 512 seeded sample strands against all beyond that, in chunks),
and each node takes d interpolated at its own arc-length fraction, so radii grow
where strands fan out towards the tips. A lone strand gets 5 % of its length.
"""

from __future__ import annotations

import numpy as np

from celhair.importers.resample import resample_count
from celhair.importers.strands import Strands, segment_lengths

FRACTIONS = 5
EXACT_UP_TO = 512
MARGIN = 1.5
LONE_STRAND_RADIUS = 0.05  # of the strand length


def kernel(x: np.ndarray) -> np.ndarray:
    """The paper's piecewise quadratic density f(x), eq. 10."""
    x = np.abs(np.asarray(x, dtype=np.float64))
    return np.where(x <= 1 / 3, 1 - 3 * x**2, np.where(x <= 1, 1.5 * (1 - x) ** 2, 0.0))


def kernel_inverse(y: float) -> float:
    """The x in [0, 1] with f(x) = y (f falls monotonically from 1 to 0)."""
    y = float(np.clip(y, 0.0, 1.0))
    return float(np.sqrt((1 - y) / 3)) if y >= 2 / 3 else float(1 - np.sqrt(y / 1.5))


def radius_per_spacing(weight: float, threshold: float) -> float:
    """r / d such that both the midpoint of two skeletons d apart and the centre
    of a square of four get a field of MARGIN * threshold."""
    target = MARGIN * threshold / weight
    pair = 1.0 / (2.0 * max(kernel_inverse(target / 2.0), 1e-3))
    square = 1.0 / (np.sqrt(2.0) * max(kernel_inverse(target / 4.0), 1e-3))
    return float(max(pair, square))


def nearest_spacing(samples: np.ndarray, seed: int = 0) -> float:
    """Median distance from a strand's sample to the nearest other strand's, (S, 3) in."""
    s = samples.shape[0]
    if s < 2:
        return 0.0
    queries = np.arange(s)
    if s > EXACT_UP_TO:
        queries = np.sort(np.random.default_rng(seed).choice(s, EXACT_UP_TO, replace=False))
    norms = np.einsum("ij,ij->i", samples, samples)
    best = np.empty(queries.size)
    for begin in range(0, queries.size, 256):
        q = queries[begin : begin + 256]
        d2 = norms[q, None] - 2.0 * samples[q] @ samples.T + norms[None, :]
        d2[np.arange(q.size), q] = np.inf
        best[begin : begin + 256] = np.sqrt(np.maximum(d2.min(axis=1), 0.0))
    return float(np.median(best))


def closing_radius(
    strands: Strands, weight: float = 1.0, threshold: float = 0.5, seed: int = 0
) -> np.ndarray:
    """Per-point radius (P,) that closes the surface between neighbouring strands."""
    lengths = strands.lengths()
    if strands.strand_count < 2:
        return np.full(strands.point_count, LONE_STRAND_RADIUS * max(float(lengths.max(initial=0.0)), 1e-6))
    samples = resample_count(strands, FRACTIONS).points.reshape(strands.strand_count, FRACTIONS, 3)
    spacing = np.array([nearest_spacing(samples[:, f], seed) for f in range(FRACTIONS)])
    fallback = LONE_STRAND_RADIUS * float(np.median(lengths))
    positive = spacing[spacing > 0]
    spacing = np.where(spacing > 0, spacing, positive.min() if positive.size else max(fallback, 1e-6))
    # Each point's arc-length fraction along its strand.
    cum = np.cumsum(segment_lengths(strands))
    ids = strands.strand_ids()
    start = cum[strands.offsets[:-1]][ids]
    frac = np.divide(cum - start, lengths[ids], out=np.zeros(strands.point_count), where=lengths[ids] > 0)
    d = np.interp(frac, np.linspace(0.0, 1.0, FRACTIONS), spacing)
    return radius_per_spacing(weight, threshold) * d
