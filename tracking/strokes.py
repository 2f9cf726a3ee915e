"""Strokes: the nodes one gesture leaves, and the skeleton curve each becomes.

Node = midpoint of the two fingertips, radius = half their distance (section
9.1), both in the strokes' parent space through the calibration. While a stroke
runs, a node is emitted whenever the midpoint has moved ``spacing`` (default
1 cm, measured in metres in the parent space) from the last node; the first node
is emitted at the start. A finished stroke with fewer than ``min_nodes`` (2)
nodes is dropped. Each kept stroke becomes one skeleton curve: points, radius
from the fingers, ``weight`` (default 1) and the blobby defaults::

    def BasisCurves "Stroke_0001" (prepend apiSchemas = ["CelHairBlobbyAPI"]) {
        int[] curveVertexCounts = [14]
        point3f[] points = [...]
        float[] primvars:celhair:radius = [...] (interpolation = "vertex")
        ...
    }
"""

from __future__ import annotations

import dataclasses

import numpy as np

from celhair.schemas import DEFAULT_THRESHOLD
from celhair.schemas.skeleton import Skeletons


@dataclasses.dataclass
class Stroke:
    """The nodes of one stroke: parent-space points and radii, and camera-space midpoints."""

    points: list[np.ndarray] = dataclasses.field(default_factory=list)
    radius: list[float] = dataclasses.field(default_factory=list)
    camera_points: list[np.ndarray] = dataclasses.field(default_factory=list)
    start_frame: int = 0
    end_frame: int = 0

    def __len__(self) -> int:
        return len(self.points)

    def skeleton(self, path: str, weight: float = 1.0, threshold: float = DEFAULT_THRESHOLD) -> Skeletons:
        n = len(self.points)
        return Skeletons(
            path=path,
            points=np.array(self.points).reshape(n, 3),
            counts=[n],
            radius=np.array(self.radius),
            weight=np.full(n, float(weight)),
            threshold=threshold,
        )


class StrokeBuilder:
    """Collects nodes while a stroke runs, spaced ``spacing`` apart."""

    def __init__(self, spacing: float = 0.01, min_nodes: int = 2, meters_per_unit: float = 1.0) -> None:
        self.spacing_units = spacing / meters_per_unit
        self.min_nodes = min_nodes
        self.current: Stroke | None = None

    @property
    def active(self) -> bool:
        return self.current is not None

    def start(self, frame: int) -> None:
        if self.current is None:
            self.current = Stroke(start_frame=frame)

    def add(self, frame: int, point: np.ndarray, radius: float, camera_point: np.ndarray) -> bool:
        """Offer the node of this frame; return whether it was emitted."""
        s = self.current
        if s is None:
            return False
        point = np.asarray(point, dtype=np.float64)
        if s.points and np.linalg.norm(point - s.points[-1]) < self.spacing_units:
            return False
        s.points.append(point)
        s.radius.append(float(radius))
        s.camera_points.append(np.asarray(camera_point, dtype=np.float64))
        s.end_frame = frame
        return True

    def finish(self) -> Stroke | None:
        """End the stroke; return it when it has enough nodes."""
        s, self.current = self.current, None
        if s is None or len(s) < self.min_nodes:
            return None
        return s
