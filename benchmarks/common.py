"""Timing helpers shared by the benchmarks. Figures are reported as ratios against
a baseline measured in the same run, never as one absolute time on its own."""

from __future__ import annotations

import time
from collections.abc import Callable


def best_of(fn: Callable[[], object], repeat: int = 3) -> float:
    """The fastest of ``repeat`` wall-clock timings of ``fn()``, in seconds."""
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def ratio(baseline_seconds: float, seconds: float) -> float:
    """How many times faster than the baseline (> 1 is faster)."""
    return baseline_seconds / seconds if seconds > 0 else float("inf")
