"""The blobby hair field of one or more skeleton prims, in world space.

The surface is where f(v) = 0 (paper eq. 9)::

    f(v) = sum_e f_density(D_e(v) / r_e) * w_e - r_threshold

with the piecewise quadratic kernel of eq. 10 (``1 - 3x^2`` to x = 1/3, then
``1.5 (1 - x)^2`` to 0 at x = 1), every node parameter interpolated by the
prim's ``celhair:spline`` (eqs. 4-8), D_e the distance to primitive e and r_e,
w_e the spline's radius and weight at the closest point. The C++ kernel
(``celhair._core.procedurals.BlobbyField``) evaluates batches with the GIL
released across threads, finding the spans near a point through Embree.

Modes
-----
``default``
    ``distance="exact"`` (Bernstein root isolation + safeguarded Newton; distance
    error below max|S'| * 2^-40) and ``primitive="curve"`` (each skeleton is one
    primitive: an isolated skeleton is a smooth tube of its interpolated radius).
``paper``
    ``distance="paper"`` (4 quadratic-minimisation + 4 Newton iterations,
    section 6.2.1) and ``primitive="span"`` (eq. 9 read literally: a sum over
    spans, which bulges at every node).

Units: stage units (``metersPerUnit`` as authored); radii scale with the cube
root of the determinant of each prim's local-to-world matrix.

Minimal USD that this evaluates::

    def BasisCurves "Wisp" (prepend apiSchemas = ["CelHairBlobbyAPI"]) {
        uniform token type = "cubic"
        uniform token basis = "catmullRom"
        uniform token wrap = "pinned"
        int[] curveVertexCounts = [3]
        point3f[] points = [(0, 0, 0), (0, 0, -0.1), (0, 0, -0.2)]
        float[] primvars:celhair:radius = [0.01, 0.01, 0.01] (interpolation = "vertex")
        float[] primvars:celhair:weight = [1, 1, 1] (interpolation = "vertex")
        uniform float celhair:threshold = 0.5
        uniform token celhair:spline = "naturalCubic"
    }
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pxr import Usd

from celhair._core import procedurals as _core
from celhair.errors import CelHairError
from celhair.schemas.skeleton import Skeletons, column_bounds, read_skeletons

MODES = {"default": ("exact", "curve"), "paper": ("paper", "span")}


MAX_COORDINATE = 1e15  # stage units: squared in float32 by the field, so far below 3.4e38 ** 0.5
MIN_RADIUS_FRACTION = 1e-7  # of a skeleton's size: float32 cannot resolve a smaller surface


def check_skeletons(sk: Skeletons, file: str | None = None) -> None:
    """Raise a CelHairError naming the prim for anything the field cannot evaluate:
    the schema's problems (non-finite data, bad counts, radius <= 0), a cubic curve
    of fewer than 2 nodes, or a curve of several nodes and zero length."""
    sk.check(file=file)
    counts = sk.counts
    if counts.size == 0:
        raise CelHairError(
            "has no curves (an empty skeleton prim)",
            file=file,
            prim=sk.path,
            fix="author curveVertexCounts and points, or deactivate the prim",
        )
    size = float(np.abs(sk.points).max(initial=0.0))
    if size > MAX_COORDINATE:
        raise CelHairError(
            f"a node lies {size:.3g} units from the origin, past the {MAX_COORDINATE:g} the field's "
            "float32 arithmetic can square",
            file=file,
            prim=sk.path,
            fix="move the skeleton near the origin or fix its units (metersPerUnit)",
        )
    if sk.points.size:
        lo, hi = column_bounds(sk.points)
        extent = float((hi - lo).max(initial=0.0))
    else:
        extent = 0.0
    smallest = float(sk.radius.min(initial=np.inf))
    if smallest < MIN_RADIUS_FRACTION * max(extent, float(sk.radius.max(initial=0.0))):
        raise CelHairError(
            f"radius {smallest:.3g} is below {MIN_RADIUS_FRACTION:g} of the skeleton's size "
            f"({extent:.3g}): no surface can be found at that scale",
            file=file,
            prim=sk.path,
            fix="author radii of a visible size, or fix the units",
        )
    if sk.spline != "linear" and counts.size and counts.min() < 2:
        bad = int(np.argmin(counts))
        raise CelHairError(
            f"curve {bad} has {int(counts[bad])} node, too few vertices for a {sk.spline} cubic (needs 2)",
            file=file,
            prim=sk.path,
            fix="add nodes, or author celhair:spline = linear for a one-node sphere",
        )
    # A curve of several nodes has zero length when every node equals its first
    # (whole arrays at once: a full head has thousands of curves).
    curve_of_node = np.repeat(np.arange(counts.size), counts)
    away = np.abs(sk.points - sk.points[sk.offsets[:-1][curve_of_node]]) > 0
    moves = away[:, 0] | away[:, 1] | away[:, 2]  # any(axis=1), a column at a time: ~4x faster
    still = (counts > 1) & (np.bincount(curve_of_node, weights=moves, minlength=counts.size) == 0)
    if still.any():
        c = int(np.argmax(still))
        raise CelHairError(
            f"curve {c} has zero length (all {int(counts[c])} nodes coincide)",
            file=file,
            prim=sk.path,
            fix="move its nodes apart or delete the curve",
        )


def world_arrays(skeletons: Sequence[Skeletons]) -> dict[str, np.ndarray]:
    """Concatenated world-space node arrays of the skeleton prims, as float32 / int32,
    plus ``prim_of_curve`` (index into ``skeletons`` of every curve)."""
    points, counts, radius, weight, prim_of_curve = [], [], [], [], []
    for i, sk in enumerate(skeletons):
        points.append(sk.world_points())
        counts.append(sk.counts)
        radius.append(sk.world_radius())
        weight.append(sk.weight)
        prim_of_curve.append(np.full(sk.curve_count, i))
    if not points:
        return {
            "points": np.zeros((0, 3), np.float32),
            "counts": np.zeros(0, np.int32),
            "radius": np.zeros(0, np.float32),
            "weight": np.zeros(0, np.float32),
            "prim_of_curve": np.zeros(0, np.int64),
        }
    return {
        "points": np.ascontiguousarray(np.concatenate(points), dtype=np.float32),
        "counts": np.ascontiguousarray(np.concatenate(counts), dtype=np.int32),
        "radius": np.ascontiguousarray(np.concatenate(radius), dtype=np.float32),
        "weight": np.ascontiguousarray(np.concatenate(weight), dtype=np.float32),
        "prim_of_curve": np.concatenate(prim_of_curve),
    }


def _as_points(points: np.ndarray, name: str = "points") -> np.ndarray:
    arr = np.ascontiguousarray(points, dtype=np.float32)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains NaN or infinity")
    return arr


class Field:
    """f, grad f and Lipschitz bounds of the skeleton prims ``skeletons``, world space.

    Parameters
    ----------
    skeletons : list of Skeletons
        Prims sharing one threshold and one spline token (their wisps blend).
    mode : {"default", "paper"}
        Presets of ``distance`` and ``primitive`` (see the module docstring).
    distance : {"exact", "paper"}, optional
        Overrides the mode's closest-point method.
    primitive : {"curve", "span"}, optional
        Overrides the mode's choice of summed primitives.
    threads : int
        Worker threads for batches; 0 uses every CPU the process may use (celhair._core.thread_count()).
    file : str, optional
        Named in errors.
    """

    def __init__(
        self,
        skeletons: Sequence[Skeletons],
        *,
        mode: str = "default",
        distance: str | None = None,
        primitive: str | None = None,
        threads: int = 0,
        file: str | None = None,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        self.skeletons = list(skeletons)
        if not self.skeletons:
            raise CelHairError("no skeleton prims (CelHairBlobbyAPI) to evaluate", file=file)
        for sk in self.skeletons:
            check_skeletons(sk, file)
        first = self.skeletons[0]
        for sk in self.skeletons[1:]:
            if sk.threshold != first.threshold or sk.spline != first.spline:
                raise CelHairError(
                    f"threshold/spline ({sk.threshold:g}, {sk.spline}) differ from {first.path}'s "
                    f"({first.threshold:g}, {first.spline}), so the prims cannot form one field",
                    file=file,
                    prim=sk.path,
                    fix="evaluate these prims as separate fields or author equal values",
                )
        self.distance, self.primitive = MODES[mode]
        self.distance = distance or self.distance
        self.primitive = primitive or self.primitive
        self.threads = int(threads)
        self.threshold = first.threshold
        self.spline = first.spline
        arrays = world_arrays(self.skeletons)
        self.prim_of_curve = arrays.pop("prim_of_curve")
        self.arrays = arrays
        self.core = _core.BlobbyField(
            arrays["points"],
            arrays["counts"],
            arrays["radius"],
            arrays["weight"],
            float(self.threshold),
            self.spline,
            self.distance,
            self.primitive,
        )

    @classmethod
    def from_stage(
        cls,
        stage: Usd.Stage,
        time: Usd.TimeCode | float = Usd.TimeCode.Default(),  # noqa: B008  (an immutable value)
        *,
        mode: str = "default",
        prims: Sequence[str] | None = None,
        **kwargs,
    ) -> Field:
        """The field of every skeleton prim on ``stage`` at ``time`` (or of ``prims``)."""
        file = stage.GetRootLayer().identifier
        skeletons = read_skeletons(stage, time)
        if prims is not None:
            wanted = set(prims)
            skeletons = [sk for sk in skeletons if sk.path in wanted]
        return cls(skeletons, mode=mode, file=file, **kwargs)

    @property
    def span_count(self) -> int:
        return int(self.core.span_count)

    def bounds(self) -> np.ndarray:
        """World bounds of every span box, (2, 3) float64."""
        boxes = self.core.span_boxes.astype(np.float64)
        return np.stack([boxes[:, :3].min(axis=0), boxes[:, 3:].max(axis=0)])

    def value(self, points: np.ndarray) -> np.ndarray:
        """f at each point, (N,) float32."""
        return self.core.value(_as_points(points), self.threads)

    def value_grad(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(f (N,), grad f (N, 3)), float32, the analytic gradient."""
        return self.core.value_grad(_as_points(points), self.threads)

    def gradient(self, points: np.ndarray) -> np.ndarray:
        """grad f at each point, (N, 3) float32."""
        return self.value_grad(points)[1]

    def lipschitz(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Upper bound of |f(x) - f(y)| / |x - y| on each segment [a_i, b_i], (M,) float32."""
        return self.core.lipschitz(_as_points(a, "a"), _as_points(b, "b"), self.threads)

    def dominant_curve(self, points: np.ndarray) -> np.ndarray:
        """Global index of the curve contributing most at each point (2**32 - 1 for none)."""
        return self.core.dominant_curve(_as_points(points), self.threads)
