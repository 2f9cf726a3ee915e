"""The calibration transform: sensor camera space -> the stage's world space.

Stored as a ``TrackingSpace`` Xform prim in the stage, whose local-to-world
matrix maps camera metres (x right, y down, z forward) to world::

    def Xform "TrackingSpace" {
        matrix4d xformOp:transform = ( (1, 0, 0, 0), (0, 0, -1, 0), (0, 1, 0, 0), (0, -0.7, 1.55, 1) )
        uniform token[] xformOpOrder = ["xformOp:transform"]
    }

or as a JSON file ``{"matrix": [[...4 rows...]]}`` in the same row-vector
convention (``world = [x, y, z, 1] @ M``). Without either, the default turns
the optical frame Z-up (X = x, Y = z, Z = -y), puts the point ``working_distance``
(0.7 m) in front of the sensor at the origin of the strokes' parent prim and
scales metres to stage units. The 3D mouse may nudge it while capturing:
:meth:`Calibration.nudged` applies a small translation and rotation.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom

from celhair.errors import CelHairError
from celhair.xform import uniform_scale

TRACKING_SPACE = "TrackingSpace"

# camera optical frame -> Z-up: rows are the images of x, y, z
_OPTICAL_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def _rotation(rx: float, ry: float, rz: float) -> np.ndarray:
    """Row-vector rotation by small angles (radians) about x, then y, then z."""
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    mx = np.array([[1, 0, 0], [0, cx, sx], [0, -sx, cx]])
    my = np.array([[cy, 0, -sy], [0, 1, 0], [sy, 0, cy]])
    mz = np.array([[cz, sz, 0], [-sz, cz, 0], [0, 0, 1]])
    return mx @ my @ mz


@dataclasses.dataclass
class Calibration:
    """Camera metres -> world, a (4, 4) row-vector matrix."""

    matrix: np.ndarray
    origin: str = "default"

    def __post_init__(self) -> None:
        self.matrix = np.asarray(self.matrix, dtype=np.float64).reshape(4, 4)
        if not np.isfinite(self.matrix).all() or abs(np.linalg.det(self.matrix[:3, :3])) < 1e-12:
            raise CelHairError(
                "the calibration matrix is singular or not finite",
                file=self.origin,
                fix="give an invertible 4x4 matrix",
            )

    def apply(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64)
        return p @ self.matrix[:3, :3] + self.matrix[3, :3]

    def scale(self) -> float:
        """The length scale of the linear part (cube root of |det|)."""
        return uniform_scale(self.matrix)

    def nudged(self, motion: np.ndarray, dt: float, speed: float = 0.05, turn: float = 0.5) -> Calibration:
        """Moved by a 3D mouse: ``motion`` (6,) deflections in [-1, 1] held for ``dt`` s move
        the world by up to ``speed`` m/s and turn it by up to ``turn`` rad/s (camera axes)."""
        m = np.asarray(motion, dtype=np.float64)
        nudge = np.eye(4)
        nudge[:3, :3] = _rotation(*(m[3:] * turn * dt))
        nudge[3, :3] = m[:3] * speed * dt
        return Calibration(nudge @ self.matrix, self.origin)


def default_calibration(
    parent_to_world: np.ndarray, meters_per_unit: float = 1.0, working_distance: float = 0.7
) -> Calibration:
    """Optical frame turned Z-up, the working point at the parent's origin, metres to units."""
    m = np.eye(4)
    m[:3, :3] = _OPTICAL_TO_Z_UP / meters_per_unit
    m[3, :3] = -np.array([0.0, 0.0, working_distance]) @ m[:3, :3]
    return Calibration(m @ np.asarray(parent_to_world, dtype=np.float64), "default")


def read_json(path: str | Path) -> Calibration:
    path = Path(path)
    try:
        data = json.loads(path.read_text())
        matrix = np.array(data["matrix"], dtype=np.float64)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CelHairError(
            f"not a calibration file ({exc})",
            file=path,
            fix='write {"matrix": [[4 numbers] x 4]} (row-vector convention)',
        ) from None
    if matrix.shape != (4, 4):
        raise CelHairError(
            f"matrix is {matrix.shape}, not 4x4", file=path, fix="give four rows of four numbers"
        )
    return Calibration(matrix, str(path))


def write_json(calibration: Calibration, path: str | Path) -> None:
    from celhair.fileio import atomic_output

    with atomic_output(path) as temp:
        Path(temp).write_text(json.dumps({"matrix": calibration.matrix.tolist()}, indent=1) + "\n")


def find_tracking_space(stage: Usd.Stage, path: str | None = None) -> Usd.Prim | None:
    """The TrackingSpace prim: at ``path``, else the first prim of that name."""
    if path:
        prim = stage.GetPrimAtPath(path)
        if not prim:
            raise CelHairError(
                "no prim at the --tracking-space path",
                file=stage.GetRootLayer().identifier,
                prim=path,
                fix="author an Xform there or leave the flag out",
            )
        return prim
    for prim in stage.Traverse():
        if prim.GetName() == TRACKING_SPACE:
            return prim
    return None


def from_stage(stage: Usd.Stage, time: Usd.TimeCode, path: str | None = None) -> Calibration | None:
    """The calibration from the stage's TrackingSpace Xform, or None when there is none."""
    prim = find_tracking_space(stage, path)
    if prim is None:
        return None
    if not UsdGeom.Xformable(prim):
        raise CelHairError(
            "TrackingSpace is not an Xform",
            file=stage.GetRootLayer().identifier,
            prim=str(prim.GetPath()),
            fix="make it an Xform with xformOp:transform",
        )
    matrix = np.array(UsdGeom.XformCache(time).GetLocalToWorldTransform(prim), dtype=np.float64)
    return Calibration(matrix, str(prim.GetPath()))
