"""Fingertip detection in a depth frame: the paper's section 9.1, steps 1-8.

1. Find the nearest valid pixel of the depth image.
2. Grow a region from it, one pixel at a time (4-neighbours).
3. Stop growing into a pixel whose depth exceeds the seed's by more than
   ``threshold`` metres, or that is nearer than the inner pixel it was reached
   from (an outer pixel turning back towards the camera belongs to another bump).
4. That region is fingertip 1.
5. Mask it; find the nearest remaining pixel.
6.-7. Grow again: fingertip 2.
8. Each fingertip's position is its region's centre: the mean pixel (u, v) at the
   region's mean depth, back-projected to camera space with the intrinsics.

Parameters (:class:`FingertipParams`), metres unless stated:

====================  =======  ==========  ================================================
name                  default  paper mode  meaning
====================  =======  ==========  ================================================
``threshold``         0.01     0.01        depth past the seed where a region stops
``rise_tolerance``    0.001    0           how much nearer an outer pixel may be (sensor noise)
``min_pixels``        20       1           smaller regions are speckle, masked and skipped
``min_depth``         0.1      0           valid depth range; 0 and NaN are always no data
``max_depth``         1.5      0 (none)
``max_extent``        0.04     0 (none)    a region wider than this is no fingertip (a wall, a palm)
``border``            16       0 (none)    a region within this many pixels of the edge is not seen whole
``separate``          True     False       a region bordering fingertip 1's is the rest of the same bump
====================  =======  ==========  ================================================

A rejected region (speckle, too wide, at the border, bordering fingertip 1) is masked like a found one
and the search goes on from the next nearest pixel, at most ``max_seeds`` times.

The region growing runs in C++ (``celhair._core.tracking.fingertip_regions``);
:mod:`celhair.tracking.fingertips_reference` is the same procedure in plain numpy,
used to check it and as the benchmark's baseline.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from celhair.errors import CelHairError
from celhair.tracking.depth_frame import DepthFrame, Intrinsics

REJECTED_LABEL = 255
STAT_COLUMNS = (
    "seed_u",
    "seed_v",
    "seed_depth",
    "pixels",
    "mean_u",
    "mean_v",
    "mean_depth",
    "u_min",
    "v_min",
    "u_max",
    "v_max",
)


@dataclasses.dataclass(frozen=True)
class FingertipParams:
    """Thresholds of the fingertip search (see the module docstring)."""

    threshold: float = 0.01
    rise_tolerance: float = 0.001
    min_pixels: int = 20
    min_depth: float = 0.1
    max_depth: float = 1.5
    max_extent: float = 0.04
    border: int = 16
    separate: bool = True
    count: int = 2
    max_seeds: int = 64

    @classmethod
    def paper(cls, threshold: float = 0.01) -> FingertipParams:
        """The paper's procedure with nothing added: no tolerance, speckle or range checks."""
        return cls(
            threshold=threshold,
            rise_tolerance=0.0,
            min_pixels=1,
            min_depth=0.0,
            max_depth=0.0,
            max_extent=0.0,
            border=0,
            separate=False,
        )

    def check(self) -> FingertipParams:
        for name in ("threshold",):
            if not np.isfinite(getattr(self, name)) or getattr(self, name) <= 0:
                raise CelHairError(
                    f"fingertip {name} = {getattr(self, name)} is not positive", fix="give metres > 0"
                )
        for name in ("rise_tolerance", "min_depth", "max_depth", "max_extent"):
            if not np.isfinite(getattr(self, name)) or getattr(self, name) < 0:
                raise CelHairError(
                    f"fingertip {name} = {getattr(self, name)} is negative", fix="give metres >= 0"
                )
        if self.min_pixels < 1 or self.count < 1 or self.max_seeds < self.count or self.border < 0:
            raise CelHairError(
                "fingertip counts must be positive and the border >= 0", fix="give whole numbers"
            )
        return self


@dataclasses.dataclass
class Fingertip:
    """One detected fingertip region."""

    position: np.ndarray  # (3,) camera space, metres
    pixel: np.ndarray  # (2,) region centre (u, v)
    seed: np.ndarray  # (2,) the nearest pixel that seeded it
    seed_depth: float
    pixels: int
    extent: float  # the region's larger side, metres
    label: int  # 1 or 2: the order found in this frame


@dataclasses.dataclass
class Detection:
    """The fingertips found in one frame, and the label image that shows their regions."""

    tips: list[Fingertip]
    labels: np.ndarray  # (H, W) uint8: 0 none, k region k, 255 rejected

    @property
    def both_seen(self) -> bool:
        return len(self.tips) == 2


def focal_length(intrinsics: Intrinsics) -> float:
    """The mean focal length in pixels, which turns a region's pixel box into metres."""
    return 0.5 * (intrinsics.fx + intrinsics.fy)


def tips_from_stats(stats: np.ndarray, intrinsics: Intrinsics) -> list[Fingertip]:
    """Fingertips from the (count, 11) region table (rows with no pixels are skipped)."""
    tips: list[Fingertip] = []
    for k, row in enumerate(np.asarray(stats, dtype=np.float64)):
        s = dict(zip(STAT_COLUMNS, row, strict=True))
        if s["pixels"] <= 0:
            continue
        z = s["mean_depth"]
        side = max(s["u_max"] - s["u_min"], s["v_max"] - s["v_min"]) + 1
        tips.append(
            Fingertip(
                position=intrinsics.backproject(s["mean_u"], s["mean_v"], z),
                pixel=np.array([s["mean_u"], s["mean_v"]]),
                seed=np.array([s["seed_u"], s["seed_v"]]),
                seed_depth=float(s["seed_depth"]),
                pixels=int(s["pixels"]),
                extent=float(side * z / focal_length(intrinsics)),
                label=k + 1,
            )
        )
    return tips


def detect_fingertips(frame: DepthFrame, params: FingertipParams | None = None) -> Detection:
    """Find up to two fingertips in a depth frame (section 9.1, in C++)."""
    from celhair._core import tracking as core

    params = params or FingertipParams()
    depth = np.ascontiguousarray(frame.depth, dtype=np.float32)
    labels = np.zeros(depth.shape, dtype=np.uint8)
    stats = core.fingertip_regions(
        depth,
        labels,
        float(params.threshold),
        float(params.rise_tolerance),
        float(params.min_depth),
        float(params.max_depth),
        int(params.min_pixels),
        float(params.max_extent),
        float(focal_length(frame.intrinsics)),
        int(params.border),
        bool(params.separate),
        int(params.count),
        int(params.max_seeds),
    )
    return Detection(tips_from_stats(stats, frame.intrinsics), labels)
