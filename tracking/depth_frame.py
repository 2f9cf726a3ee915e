"""Depth frames and pinhole intrinsics shared by every depth source.

A :class:`DepthFrame` holds depth in metres (float32, ``0`` or NaN where the
sensor saw nothing), the capture time in seconds and the :class:`Intrinsics`
that back-project a pixel to camera space. Camera space is the sensor's optical
frame, in metres: x right, y down, z forward (away from the sensor). Pixel
centres sit on integer coordinates (u right, v down), as in OpenCV and the
RealSense SDK.

Back-projection of pixel (u, v) at depth z::

    x = (u - cx) * z / fx,   y = (v - cy) * z / fy,   z = z
"""

from __future__ import annotations

import dataclasses

import numpy as np

from celhair.errors import CelHairError
from celhair.json_values import number, obj

MAX_SIDE = 16384  # pixels: larger than any depth sensor's frame


@dataclasses.dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of a depth sensor (pixels)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def backproject(self, u: np.ndarray, v: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Camera-space points (..., 3) in metres of pixels (u, v) at depths z."""
        u, v, z = (np.asarray(a, dtype=np.float64) for a in (u, v, z))
        return np.stack([(u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z], axis=-1)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates (..., 2) of camera-space points (..., 3)."""
        p = np.asarray(points, dtype=np.float64)
        z = p[..., 2]
        return np.stack([p[..., 0] * self.fx / z + self.cx, p[..., 1] * self.fy / z + self.cy], axis=-1)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, data: object, *, file: str | None = None) -> Intrinsics:
        """Intrinsics from a dict with width, height, fx, fy (or f), cx, cy: sizes
        1..MAX_SIDE pixels, focal lengths positive, every value finite."""
        fix = "give width, height, fx, fy (or f), cx, cy in pixels"
        data = obj(data, "intrinsics", file, optional=False)
        missing = [k for k in ("width", "height", "cx", "cy") if data.get(k) is None]
        f = data.get("f", data.get("focal_length"))
        if data.get("fx", f) is None:
            missing.append("fx")
        if missing:
            raise CelHairError(f"intrinsics lack {', '.join(missing)}", file=file, fix=fix)
        width, height = (number(data[k], k, file, low=1, high=MAX_SIDE) for k in ("width", "height"))
        if width != int(width) or height != int(height):
            raise CelHairError(f"intrinsics size {width}x{height} is not whole pixels", file=file, fix=fix)
        fx = number(data.get("fx", f), "fx", file, above=0)
        fy = number(data.get("fy", f if f is not None else fx), "fy", file, above=0)
        cx, cy = (number(data[k], k, file) for k in ("cx", "cy"))
        return cls(int(width), int(height), fx, fy, cx, cy)


@dataclasses.dataclass
class DepthFrame:
    """One depth image in metres with its timestamp and intrinsics.

    Attributes
    ----------
    depth : ndarray (H, W) float32
        Metres along the optical axis; 0 or NaN = no data.
    time : float
        Capture time in seconds (monotonic within a source).
    intrinsics : Intrinsics
    index : int
        Frame number within the source (for names of preview files).
    """

    depth: np.ndarray
    time: float
    intrinsics: Intrinsics
    index: int = 0

    def __post_init__(self) -> None:
        self.depth = np.ascontiguousarray(self.depth, dtype=np.float32)
        if self.depth.ndim != 2:
            raise CelHairError(
                f"a depth frame must be a 2-D (H, W) image, got shape {self.depth.shape}",
                fix="record or export single-channel depth frames",
            )
        h, w = self.depth.shape
        if (w, h) != (self.intrinsics.width, self.intrinsics.height):
            raise CelHairError(
                f"depth frame is {w}x{h} but the intrinsics are for "
                f"{self.intrinsics.width}x{self.intrinsics.height}",
                fix="give the intrinsics of this sensor mode",
            )

    def valid(self) -> np.ndarray:
        """Mask of pixels with data."""
        d = self.depth
        return np.isfinite(d) & (d > 0)
