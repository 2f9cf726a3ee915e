"""The viewport's own camera: orbiting a target point around the stage's up axis.

Blender's middle-mouse navigation drives it (``window.py``): drag to orbit,
Shift+drag to pan, wheel to zoom, F to frame the selection. It starts as the
shot camera (same position and field of view) looking at the head, and yields
a :class:`PinholeCamera` for the renderer and the overlay, so both see exactly
what the shot camera would with the same parameters.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from celhair.render.camera import PinholeCamera

ORBIT_RADIANS_PER_PIXEL = 0.008
ZOOM_PER_STEP = 0.85


@dataclasses.dataclass
class OrbitCamera:
    target: np.ndarray  # (3,) the point orbited
    distance: float  # from the target to the eye
    azimuth: float  # radians around the up axis
    elevation: float  # radians above the horizontal plane
    tan_y: float  # half the vertical field of view, as a tangent
    up_axis: str = "Z"

    @property
    def world_up(self) -> np.ndarray:
        return np.array([0.0, 1.0, 0.0]) if self.up_axis == "Y" else np.array([0.0, 0.0, 1.0])

    def _to_world(self, v: np.ndarray) -> np.ndarray:
        """Z-up coordinates (x, y, z) into the stage's up axis convention."""
        return np.array([v[0], v[2], -v[1]]) if self.up_axis == "Y" else v

    def _from_world(self, v: np.ndarray) -> np.ndarray:
        return np.array([v[0], -v[2], v[1]]) if self.up_axis == "Y" else v

    @classmethod
    def from_pinhole(cls, camera: PinholeCamera, target: np.ndarray, up_axis: str = "Z") -> OrbitCamera:
        """The orbit camera at the shot camera's position and field of view, aimed at ``target``."""
        orbit = cls(np.asarray(target, float), 1.0, 0.0, 0.0, float(camera.tan_y), up_axis)
        offset = orbit._from_world(np.asarray(camera.origin, float) - orbit.target)
        orbit.distance = float(np.linalg.norm(offset)) or 1.0
        orbit.azimuth = math.atan2(offset[1], offset[0])
        orbit.elevation = math.asin(max(-1.0, min(1.0, offset[2] / orbit.distance)))
        return orbit

    def back(self) -> np.ndarray:
        """Unit vector from the target towards the eye."""
        ce = math.cos(self.elevation)
        return self._to_world(
            np.array([ce * math.cos(self.azimuth), ce * math.sin(self.azimuth), math.sin(self.elevation)])
        )

    def pinhole(self, width: int, height: int) -> PinholeCamera:
        back = self.back()
        right = np.cross(self.world_up, back)
        right /= np.linalg.norm(right)
        up = np.cross(back, right)
        origin = self.target + self.distance * back
        matrix = np.eye(4)
        matrix[0, :3], matrix[1, :3], matrix[2, :3], matrix[3, :3] = right, up, back, origin
        return PinholeCamera(
            path="<orbit>",
            origin=origin,
            right=right,
            up=up,
            back=back,
            tan_x=self.tan_y * width / height,
            tan_y=self.tan_y,
            offset_x=0.0,
            offset_y=0.0,
            near=0.01 * self.distance,
            far=1000.0 * self.distance,
            camera_to_world=matrix,
        )

    def orbit(self, dx: float, dy: float) -> None:
        """Turn by a mouse drag of (dx, dy) pixels."""
        self.azimuth -= dx * ORBIT_RADIANS_PER_PIXEL
        limit = math.radians(89.0)
        self.elevation = max(-limit, min(limit, self.elevation + dy * ORBIT_RADIANS_PER_PIXEL))

    def pan(self, dx: float, dy: float, height: int) -> None:
        """Slide the target so the scene follows a drag of (dx, dy) pixels."""
        camera = self.pinhole(height, height)
        per_pixel = 2.0 * self.distance * self.tan_y / height
        self.target = self.target - camera.right * dx * per_pixel + camera.up * dy * per_pixel

    def zoom(self, steps: float) -> None:
        """Move towards (steps > 0) or away from the target."""
        self.distance *= ZOOM_PER_STEP**steps

    def frame(self, center: np.ndarray, radius: float) -> None:
        """Aim at ``center`` from far enough that a sphere of ``radius`` fills the view."""
        self.target = np.asarray(center, float)
        self.distance = max(radius, 1e-4) / math.sin(math.atan(self.tan_y)) * 1.1
