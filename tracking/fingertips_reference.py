"""Section 9.1 fingertip regions in plain numpy: the reference for the C++ kernel.

The same procedure as :mod:`celhair.tracking.fingertips`, written the
straightforward way: ``argmin`` for the nearest free pixel, then the region grows
one ring at a time with whole-image array operations (a pixel joins when a
4-neighbour that joined in the previous ring passes both stopping rules towards
it) until a ring adds nothing. Tests compare its label image with the kernel's;
the benchmark times both.
"""

from __future__ import annotations

import numpy as np

from celhair.tracking.fingertips import REJECTED_LABEL, FingertipParams

# (dv, du) from an inner pixel to the outer one.
_STEPS = ((0, -1), (0, 1), (-1, 0), (1, 0))


def _shift(a: np.ndarray, dv: int, du: int, fill) -> np.ndarray:
    """``out[v, u] = a[v - dv, u - du]`` (the value at the inner neighbour)."""
    out = np.full_like(a, fill)
    h, w = a.shape
    out[max(dv, 0) : h + min(dv, 0), max(du, 0) : w + min(du, 0)] = a[
        max(-dv, 0) : h + min(-dv, 0), max(-du, 0) : w + min(-du, 0)
    ]
    return out


def fingertip_regions_numpy(
    depth: np.ndarray, params: FingertipParams, focal: float
) -> tuple[np.ndarray, np.ndarray]:
    """(labels (H, W) uint8, stats (count, 11)) like ``_core.tracking.fingertip_regions``."""
    depth = np.asarray(depth, dtype=np.float32)
    h, w = depth.shape
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(depth) & (depth > 0) & (depth >= params.min_depth)
        if params.max_depth > 0:
            valid &= depth <= params.max_depth
    labels = np.zeros((h, w), dtype=np.uint8)
    stats = np.zeros((params.count, 11))
    stats[:, :2] = -1
    search = np.where(valid, depth, np.inf)
    found = 0
    for _ in range(params.max_seeds):
        if found >= params.count:
            break
        free = np.where(labels == 0, search, np.inf)
        seed = int(np.argmin(free))
        if not np.isfinite(free.flat[seed]):
            break
        seed_depth = depth.flat[seed]
        allowed = valid & (labels == 0) & (depth <= seed_depth + np.float32(params.threshold))
        region = np.zeros((h, w), dtype=bool)
        region.flat[seed] = True
        ring = region.copy()
        while ring.any():
            grown = np.zeros_like(region)
            for dv, du in _STEPS:
                inner_in_ring = _shift(ring, dv, du, False)
                inner_depth = _shift(depth, dv, du, np.float32(np.nan))
                grown |= inner_in_ring & (depth >= inner_depth - np.float32(params.rise_tolerance))
            ring = grown & allowed & ~region
            region |= ring
        count = int(region.sum())
        vs, us = np.nonzero(region)
        zs = depth[region].astype(np.float64)
        extent = (max(us.max() - us.min(), vs.max() - vs.min()) + 1) * zs.mean() / np.float32(focal)
        speckle = count < params.min_pixels
        too_wide = params.max_extent > 0 and extent > np.float32(params.max_extent)
        b = params.border
        on_border = b > 0 and (us.min() < b or vs.min() < b or us.max() >= w - b or vs.max() >= h - b)
        grown = region.copy()
        for dv, du in _STEPS:
            grown |= _shift(region, dv, du, False)
        near = labels[grown & ~region]
        joined = params.separate and bool(((near > 0) & (near < REJECTED_LABEL)).any())
        if speckle or too_wide or on_border or joined:
            labels[region] = REJECTED_LABEL
            continue
        labels[region] = found + 1
        stats[found] = [
            seed % w,
            seed // w,
            seed_depth,
            count,
            us.mean(),
            vs.mean(),
            zs.mean(),
            us.min(),
            vs.min(),
            us.max(),
            vs.max(),
        ]
        found += 1
    return labels, stats
