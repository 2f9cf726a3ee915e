"""Fingertip detection (section 9.1) on 640x480 depth frames, on one core: the C++
kernel through ``detect_fingertips`` against the same steps in plain numpy
(``fingertips_reference``), both timed in this run on the same frames.

Frames: the 8 real SR305 frames of ``../shared/data/hand-depth-sr305/20210326-230536``
(when present) and 8 synthetic frames of the default script with sensor-like noise
and holes. Target: at least 120 frames per second (sensors deliver 30-90).
"""

from __future__ import annotations

import contextlib
import os
import time
from pathlib import Path

import numpy as np

from benchmarks.common import best_of, ratio
from celhair.tracking.fingertips import FingertipParams, detect_fingertips, focal_length
from celhair.tracking.fingertips_reference import fingertip_regions_numpy
from celhair.tracking.synthetic_source import SyntheticSource

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "hand-depth-sr305" / "20210326-230536"


@contextlib.contextmanager
def one_core():
    """Pin the process to one CPU while timing (the kernel is single-threaded anyway)."""
    if not hasattr(os, "sched_getaffinity"):
        yield
        return
    saved = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(saved)})
    try:
        yield
    finally:
        os.sched_setaffinity(0, saved)


def _frames() -> dict[str, list]:
    sets = {}
    if REAL.is_dir():
        from celhair.tracking.image_sequence import ImageSequenceSource

        sets["sr305"] = list(ImageSequenceSource(REAL))
    synthetic = SyntheticSource(noise=0.0007, holes=0.02, seed=1)
    sets["synthetic"] = [f for f in synthetic if 10 <= f.index < 90 and f.index % 10 == 0]
    return sets


def run() -> dict:
    params = FingertipParams()
    out: dict = {"target_fps": 120, "frame_size": "640x480", "cores": 1}
    with one_core():
        for name, frames in _frames().items():
            for f in frames:  # warm up, and check both give the same regions
                labels, _ = fingertip_regions_numpy(f.depth, params, focal_length(f.intrinsics))
                assert np.array_equal(detect_fingertips(f, params).labels, labels)
            kernel = best_of(lambda fr=frames: [detect_fingertips(f, params) for f in fr], repeat=20)
            start = time.perf_counter()
            for f in frames:
                fingertip_regions_numpy(f.depth, params, focal_length(f.intrinsics))
            numpy_s = time.perf_counter() - start
            n = len(frames)
            out[name] = {
                "frames": n,
                "kernel_fps": round(n / kernel, 1),
                "numpy_fps": round(n / numpy_s, 2),
                "speedup_vs_numpy": round(ratio(numpy_s, kernel), 1),
                "kernel_fps_over_target": round(n / kernel / 120.0, 2),
            }
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
