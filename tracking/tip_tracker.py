"""Fingertips across frames: labels by the nearer pairing, then robust smoothing.

Section 9.1 finds the two fingertips of each frame independently, so their order
is arbitrary. Labels carry over by comparing the two ways of pairing the current
tips with the previous ones and keeping the one with the smaller summed distance
(one tip alone takes the nearer label). Positions are then smoothed over the last
``window`` frames: average, drop samples far from the average, average again --
so a frame where detection failed and a tip jumped does not drag the position.

Parameters: ``window`` 5 frames; ``rule`` ``"mad"`` (default: drop samples
farther from the per-axis median than ``k`` = 4 median distances, then average)
or ``"sigma"`` (paper mode: drop samples farther from the mean than ``k`` = 2
root-mean-square distances, then average again); ``floor`` 5 mm: samples this
close are always kept (noise is not an outlier).
"""

from __future__ import annotations

import collections
import dataclasses

import numpy as np

LABELS = (1, 2)


def pair_labels(previous: dict[int, np.ndarray | None], tips: list[np.ndarray]) -> dict[int, np.ndarray]:
    """Assign this frame's tips (0-2 positions) to labels 1, 2 by the nearer pairing."""
    known = {k: p for k, p in previous.items() if p is not None}
    if not tips:
        return {}
    if len(tips) == 2:
        a, b = tips
        if len(known) == 2:
            p1, p2 = known[1], known[2]
            straight = np.linalg.norm(a - p1) + np.linalg.norm(b - p2)
            crossed = np.linalg.norm(a - p2) + np.linalg.norm(b - p1)
            return {1: a, 2: b} if straight <= crossed else {1: b, 2: a}
        if len(known) == 1:
            (k, p), other = next(iter(known.items())), 3 - next(iter(known))
            near, far = (a, b) if np.linalg.norm(a - p) <= np.linalg.norm(b - p) else (b, a)
            return {k: near, other: far}
        return {1: a, 2: b}
    (tip,) = tips
    if not known:
        return {1: tip}
    k = min(known, key=lambda label: np.linalg.norm(tip - known[label]))
    return {k: tip}


def robust_mean(samples: np.ndarray, rule: str = "mad", k: float = 4.0, floor: float = 0.005) -> np.ndarray:
    """Mean of (n, 3) samples after dropping those far from a first centre.

    ``"sigma"`` (the paper): centre = the mean, drop beyond ``k`` RMS distances.
    ``"mad"``: centre = the per-axis median, drop beyond ``k`` median distances --
    still right when two of five samples are bad, where one mean is already off.
    """
    samples = np.asarray(samples, dtype=np.float64).reshape(-1, 3)
    mean = samples.mean(axis=0)
    if samples.shape[0] < 3:
        return mean
    centre = np.median(samples, axis=0) if rule == "mad" else mean
    d = np.linalg.norm(samples - centre, axis=1)
    scale = np.median(d) if rule == "mad" else np.sqrt(np.mean(d * d))
    keep = d <= max(floor, k * scale)
    return samples[keep].mean(axis=0) if keep.any() else mean


@dataclasses.dataclass(frozen=True)
class SmoothingParams:
    window: int = 5
    rule: str = "mad"
    k: float = 4.0
    floor: float = 0.005

    @classmethod
    def paper(cls, window: int = 5) -> SmoothingParams:
        return cls(window=window, rule="sigma", k=2.0, floor=0.0)


class TipTracker:
    """Labels and smooths fingertips frame by frame."""

    def __init__(self, params: SmoothingParams | None = None) -> None:
        self.params = params or SmoothingParams()
        self.history: dict[int, collections.deque] = {k: collections.deque() for k in LABELS}
        self.smoothed: dict[int, np.ndarray | None] = {k: None for k in LABELS}
        self.frame = -1

    def update(self, tips: list[np.ndarray]) -> dict[int, np.ndarray | None]:
        """Feed one frame's detected tip positions; return the smoothed position per label
        (None for a label with no sample in the last ``window`` frames)."""
        self.frame += 1
        labelled = pair_labels(self.smoothed, [np.asarray(t, dtype=np.float64) for t in tips])
        p = self.params
        for label in LABELS:
            queue = self.history[label]
            if label in labelled:
                queue.append((self.frame, labelled[label]))
            while queue and queue[0][0] <= self.frame - p.window:
                queue.popleft()
            self.smoothed[label] = (
                robust_mean(np.array([s for _, s in queue]), p.rule, p.k, p.floor) if queue else None
            )
        return dict(self.smoothed)
