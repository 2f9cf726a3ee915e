"""Hair skeletons as numpy arrays, read from and written to USD.

A :class:`Skeletons` is one ``BasisCurves`` prim with ``CelHairBlobbyAPI``: each
curve is one skeleton (one thin wisp), each vertex a node with a blobby radius
and weight. Reading goes through UsdGeom at a time code; writing goes through
Sdf specs inside one ``Sdf.ChangeBlock``, which is what makes authoring tens of
thousands of curves fast (``UsdStage.DefinePrim`` is slow in bulk and fails
inside a change block).

Minimal USD written for one skeleton of three nodes::

    def BasisCurves "Wisp" (prepend apiSchemas = ["CelHairBlobbyAPI"]) {
        uniform token type = "cubic"
        uniform token basis = "catmullRom"
        uniform token wrap = "pinned"
        int[] curveVertexCounts = [3]
        point3f[] points = [(0, 0, 0), (0, 0, -0.1), (0, 0, -0.2)]
        float3[] extent = [(-0.01, -0.01, -0.21), (0.01, 0.01, 0.01)]
        float[] widths = [0.02, 0.02, 0.02] (interpolation = "vertex")
        float[] primvars:celhair:radius = [0.01, 0.01, 0.01] (interpolation = "vertex")
        float[] primvars:celhair:weight = [1, 1, 1] (interpolation = "vertex")
        uniform float celhair:threshold = 0.5
        uniform token celhair:kernel = "piecewiseQuadratic"
        uniform token celhair:spline = "naturalCubic"
    }
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence

import numpy as np
from pxr import Sdf, Usd, UsdGeom, Vt

from celhair.errors import CelHairError
from celhair.schemas import (
    BLOBBY_API,
    DEFAULT_THRESHOLD,
    KERNEL,
    KERNELS,
    RADIUS,
    SPLINE,
    SPLINES,
    THRESHOLD,
    WEIGHT,
)
from celhair.usd_specs import attribute_spec, define_prim_spec, float_array, vec3f_array
from celhair.xform import uniform_scale

# (what is wrong, how to fix it)
Problem = tuple[str, str]
DEFAULT_TIME = Usd.TimeCode.Default()


@dataclasses.dataclass
class Skeletons:
    """The skeletons of one BasisCurves prim, as numpy arrays in prim-local space.

    Attributes
    ----------
    path : str
        Prim path.
    points : ndarray (N, 3) float64
        Node positions, all curves concatenated.
    counts : ndarray (C,) int64
        Nodes per curve (``curveVertexCounts``); sums to N.
    radius, weight : ndarray (N,) float64
        Per-node blobby distribution radius r_e (stage units) and weight w_e.
    threshold : float
        The groom's iso-value r_threshold.
    spline, kernel : str
        Interpolation and density kernel tokens (see ``schemas/schema.usda``).
    local_to_world : ndarray (4, 4) float64
        The prim's local-to-world matrix at the time read, in USD's row-vector
        convention (``world = [p, 1] @ local_to_world``).
    """

    path: str
    points: np.ndarray
    counts: np.ndarray
    radius: np.ndarray
    weight: np.ndarray
    threshold: float = DEFAULT_THRESHOLD
    spline: str = "naturalCubic"
    kernel: str = "piecewiseQuadratic"
    local_to_world: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(4))

    def __post_init__(self) -> None:
        self.points = np.asarray(self.points, dtype=np.float64).reshape(-1, 3)
        self.counts = np.asarray(self.counts, dtype=np.int64).reshape(-1)
        self.radius = np.asarray(self.radius, dtype=np.float64).reshape(-1)
        self.weight = np.asarray(self.weight, dtype=np.float64).reshape(-1)
        self.threshold = float(self.threshold)
        self.local_to_world = np.asarray(self.local_to_world, dtype=np.float64).reshape(4, 4)

    @property
    def curve_count(self) -> int:
        return int(self.counts.size)

    @property
    def node_count(self) -> int:
        return int(self.points.shape[0])

    @property
    def offsets(self) -> np.ndarray:
        """Start index of each curve's nodes, plus the total at the end: (C + 1,)."""
        return np.concatenate([[0], np.cumsum(self.counts)])

    def curve(self, i: int) -> slice:
        """The node slice of curve ``i``."""
        off = self.offsets
        return slice(int(off[i]), int(off[i + 1]))

    def world_points(self) -> np.ndarray:
        """Node positions in world space, (N, 3) float64."""
        m = self.local_to_world
        return self.points @ m[:3, :3] + m[3, :3]

    def world_radius(self) -> np.ndarray:
        """Node radii in world space, (N,) float64: scaled by the transform's
        :func:`celhair.xform.uniform_scale`."""
        return self.radius * uniform_scale(self.local_to_world)

    def extent(self) -> np.ndarray:
        """Local bounds of the nodes grown by their radius: (2, 3) float64."""
        return points_extent(self.points, self.radius)

    def problems(self) -> list[Problem]:
        """Everything wrong with these arrays, as (what, fix) pairs; empty when valid."""
        return skeleton_problems(
            self.points, self.counts, self.radius, self.weight, self.threshold, self.spline, self.kernel
        )

    def check(self, file: str | None = None) -> Skeletons:
        """Raise a CelHairError for the first problem found; return self when valid."""
        found = self.problems()
        if found:
            what, fix = found[0]
            raise CelHairError(what, file=file, prim=self.path, fix=fix)
        return self


def column_bounds(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The smallest and the largest value of each column of ``values`` (N, K), at least
    one row: the same values as ``min``/``max(axis=0)`` (NaN included), taken a column at
    a time because numpy reduces a long (N, 3) array's first axis ~20x slower (a full
    head's 14,400 nodes: 0.47 ms a bound, against 0.03 ms)."""
    columns = np.asarray(values).T
    return np.array([c.min() for c in columns]), np.array([c.max() for c in columns])


def points_extent(points: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Bounds of the nodes grown by their radius, (2, 3); zeros when there are none."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if points.shape[0] == 0:
        return np.zeros((2, 3))
    r = np.abs(np.asarray(radius, dtype=np.float64).reshape(-1, 1))
    if r.shape[0] != points.shape[0]:
        r = np.full((points.shape[0], 1), float(r.max()) if r.size else 0.0)
    return np.stack([column_bounds(points - r)[0], column_bounds(points + r)[1]])


def skeleton_problems(
    points: np.ndarray,
    counts: np.ndarray,
    radius: np.ndarray | None,
    weight: np.ndarray | None,
    threshold: float | None,
    spline: str | None = "naturalCubic",
    kernel: str | None = "piecewiseQuadratic",
) -> list[Problem]:
    """Check skeleton arrays; shared by :meth:`Skeletons.check` and the validator."""
    out: list[Problem] = []
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    counts = np.asarray(counts, dtype=np.int64).reshape(-1)
    n = points.shape[0]
    if counts.size and counts.min() < 1:
        out.append(
            (
                f"curveVertexCounts has a curve of {int(counts.min())} nodes",
                "every curve needs at least one node",
            )
        )
    if int(counts.sum()) != n:
        out.append(
            (
                f"curveVertexCounts sums to {int(counts.sum())} but there are {n} points",
                "author one count per curve that adds up to the number of points",
            )
        )
    if not np.isfinite(points).all():
        bad = int(np.flatnonzero(~np.isfinite(points).all(axis=1))[0])
        out.append((f"point {bad} is not finite (NaN or infinity)", "fix or remove that node"))
    for name, values in ((RADIUS, radius), (WEIGHT, weight)):
        if values is None:
            out.append((f"{name} is not authored", f"author {name} with one value per curve vertex"))
            continue
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        if values.size != n:
            out.append(
                (
                    f"{name} has {values.size} values for {n} points",
                    "author one value per curve vertex (vertex interpolation)",
                )
            )
            continue
        if not np.isfinite(values).all():
            bad = int(np.flatnonzero(~np.isfinite(values))[0])
            out.append((f"{name}[{bad}] is not finite", "author finite values"))
        elif name == RADIUS and n and values.min() <= 0:
            bad = int(np.argmin(values))
            out.append(
                (f"{name}[{bad}] = {values[bad]:g} is not positive", "author a radius greater than zero")
            )
    if threshold is None or not np.isfinite(threshold) or threshold <= 0:
        out.append(
            (f"{THRESHOLD} = {threshold} is not a positive number", f"author {THRESHOLD} greater than zero")
        )
    if spline is not None and spline not in SPLINES:
        out.append((f"{SPLINE} = {spline!r} is not one of {', '.join(SPLINES)}", "pick an allowed token"))
    if kernel is not None and kernel not in KERNELS:
        out.append((f"{KERNEL} = {kernel!r} is not one of {', '.join(KERNELS)}", "pick an allowed token"))
    return out


# ---- reading ------------------------------------------------------------------


def has_blobby_api(prim: Usd.Prim) -> bool:
    """Whether the prim has CelHairBlobbyAPI applied (authored in its apiSchemas)."""
    return BLOBBY_API in prim.GetAppliedSchemas()


def skeleton_prims(stage: Usd.Stage) -> list[Usd.Prim]:
    """Every active, defined prim with CelHairBlobbyAPI, in traversal order."""
    return [prim for prim in stage.Traverse() if has_blobby_api(prim)]


def _primvar_values(prim: Usd.Prim, name: str, time: Usd.TimeCode) -> np.ndarray | None:
    primvar = UsdGeom.Primvar(prim.GetAttribute(name))
    if not primvar or not primvar.HasValue():
        return None
    value = primvar.ComputeFlattened(time)
    return None if value is None else np.asarray(value, dtype=np.float64)


def read_prim(
    prim: Usd.Prim,
    time: Usd.TimeCode | float = DEFAULT_TIME,
    *,
    check: bool = True,
    file: str | None = None,
    xform_cache: UsdGeom.XformCache | None = None,
) -> Skeletons:
    """Read one skeleton prim at ``time``; with ``check``, raise on bad data."""
    time = Usd.TimeCode(time)
    path = str(prim.GetPath())
    curves = UsdGeom.BasisCurves(prim)
    if not curves:
        raise CelHairError(
            f"has {BLOBBY_API} but is a {prim.GetTypeName() or 'typeless prim'}, not BasisCurves",
            file=file,
            prim=path,
            fix=f"apply {BLOBBY_API} only to BasisCurves prims",
        )
    points = curves.GetPointsAttr().Get(time)
    counts = curves.GetCurveVertexCountsAttr().Get(time)
    radius = _primvar_values(prim, RADIUS, time)
    weight = _primvar_values(prim, WEIGHT, time)
    threshold = prim.GetAttribute(THRESHOLD).Get()
    spline = prim.GetAttribute(SPLINE).Get()
    kernel = prim.GetAttribute(KERNEL).Get()
    points = np.zeros((0, 3)) if points is None else np.asarray(points, dtype=np.float64)
    counts = np.zeros(0, dtype=np.int64) if counts is None else np.asarray(counts, dtype=np.int64)
    if check:
        found = skeleton_problems(points, counts, radius, weight, threshold, spline, kernel)
        for what, fix in found:
            raise CelHairError(what, file=file, prim=path, fix=fix)
        for name in (RADIUS, WEIGHT):
            interp = UsdGeom.Primvar(prim.GetAttribute(name)).GetInterpolation()
            if interp != UsdGeom.Tokens.vertex:
                raise CelHairError(
                    f"{name} has {interp} interpolation",
                    file=file,
                    prim=path,
                    fix="author interpolation = vertex",
                )
    cache = xform_cache if xform_cache is not None else UsdGeom.XformCache(time)
    matrix = np.array(cache.GetLocalToWorldTransform(prim), dtype=np.float64)
    n = points.shape[0]
    return Skeletons(
        path=path,
        points=points,
        counts=counts,
        radius=radius if radius is not None else np.zeros(n),
        weight=weight if weight is not None else np.zeros(n),
        threshold=DEFAULT_THRESHOLD if threshold is None else float(threshold),
        spline=spline or "naturalCubic",
        kernel=kernel or "piecewiseQuadratic",
        local_to_world=matrix,
    )


def read_skeletons(
    stage: Usd.Stage,
    time: Usd.TimeCode | float = DEFAULT_TIME,
    *,
    check: bool = True,
) -> list[Skeletons]:
    """Read every skeleton prim of the stage at ``time`` (the strongest layer's values,
    a simulation layer's time samples included)."""
    time = Usd.TimeCode(time)
    file = stage.GetRootLayer().identifier
    cache = UsdGeom.XformCache(time)
    return [read_prim(p, time, check=check, file=file, xform_cache=cache) for p in skeleton_prims(stage)]


# ---- writing ------------------------------------------------------------------


def _preview_topology(spline: str) -> tuple[str, str, str]:
    """(type, basis, wrap) of the BasisCurves preview that best matches a spline:
    an interpolating cubic through every node, reaching both ends."""
    if spline == "linear":
        return "linear", "bezier", "nonperiodic"
    return "cubic", "catmullRom", "pinned"


_ARRAY_PROPERTIES = (
    ("curveVertexCounts", Sdf.ValueTypeNames.IntArray, None),
    ("points", Sdf.ValueTypeNames.Point3fArray, None),
    ("extent", Sdf.ValueTypeNames.Float3Array, None),
    ("widths", Sdf.ValueTypeNames.FloatArray, "vertex"),
    (RADIUS, Sdf.ValueTypeNames.FloatArray, "vertex"),
    (WEIGHT, Sdf.ValueTypeNames.FloatArray, "vertex"),
)
_templates: dict[tuple[str, str], Sdf.Layer] = {}


def _template(spline: str, kernel: str) -> Sdf.Layer:
    """A layer holding one fully specified skeleton prim at /T without array values.

    Each prim written is a copy of it (one C++ ``Sdf.CopySpec`` call) with its
    arrays set afterwards: several times faster than creating a dozen attribute
    specs per prim from Python.
    """
    key = (spline, kernel)
    if key not in _templates:
        layer = Sdf.Layer.CreateAnonymous("celhair-skeleton-template")
        spec = define_prim_spec(layer, "/T", "BasisCurves")
        spec.SetInfo("apiSchemas", Sdf.TokenListOp.Create(prependedItems=[BLOBBY_API]))
        curve_type, basis, wrap = _preview_topology(spline)
        attribute_spec(spec, "type", Sdf.ValueTypeNames.Token, curve_type, uniform=True)
        attribute_spec(spec, "basis", Sdf.ValueTypeNames.Token, basis, uniform=True)
        attribute_spec(spec, "wrap", Sdf.ValueTypeNames.Token, wrap, uniform=True)
        for name, type_name, interpolation in _ARRAY_PROPERTIES:
            attribute_spec(spec, name, type_name, None, interpolation=interpolation)
        attribute_spec(spec, THRESHOLD, Sdf.ValueTypeNames.Float, DEFAULT_THRESHOLD, uniform=True)
        attribute_spec(spec, KERNEL, Sdf.ValueTypeNames.Token, kernel, uniform=True)
        attribute_spec(spec, SPLINE, Sdf.ValueTypeNames.Token, spline, uniform=True)
        _templates[key] = layer
    return _templates[key]


def _author(layer: Sdf.Layer, sk: Skeletons, extent: np.ndarray) -> None:
    path = Sdf.Path(sk.path)
    if not layer.GetPrimAtPath(path.GetParentPath()):
        Sdf.CreatePrimInLayer(layer, path.GetParentPath())
    if not Sdf.CopySpec(_template(sk.spline, sk.kernel), "/T", layer, path):
        raise CelHairError("could not author the skeleton prim", file=layer.identifier, prim=sk.path)
    values = (
        Vt.IntArray.FromNumpy(sk.counts.astype(np.int32)),
        vec3f_array(sk.points),
        vec3f_array(extent),
        float_array(2.0 * sk.radius),
        float_array(sk.radius),
        float_array(sk.weight),
    )
    for (name, _, _), value in zip(_ARRAY_PROPERTIES, values, strict=True):
        layer.GetAttributeAtPath(path.AppendProperty(name)).default = value
    layer.GetAttributeAtPath(path.AppendProperty(THRESHOLD)).default = sk.threshold


def write_skeletons(layer: Sdf.Layer, skeletons: Iterable[Skeletons], *, check: bool = True) -> None:
    """Author skeleton prims into ``layer`` with Sdf specs, in one change block.

    Every property is written explicitly (curve type, basis, wrap, primvar
    interpolation, ``widths`` = 2 * radius, ``extent``), so stock tools without
    the plugin read the same values. Parent prims that do not exist yet are
    created as ``over``; define them first (:func:`celhair.usd_specs.define_prim_spec`) to give them
    a type. With ``check``, bad arrays raise before anything is authored.
    """
    skeletons = list(skeletons)
    if check and not _all_valid(skeletons):
        for sk in skeletons:  # find and report the first bad prim
            sk.check(file=layer.identifier)
    extents = _extents(skeletons)
    with Sdf.ChangeBlock():
        for sk, extent in zip(skeletons, extents, strict=True):
            _author(layer, sk, extent)


def _concat(skeletons: list[Skeletons], field: str) -> np.ndarray:
    return np.concatenate([getattr(sk, field) for sk in skeletons]) if skeletons else np.zeros(0)


def _all_valid(skeletons: list[Skeletons]) -> bool:
    """One vectorised pass over every prim's arrays: True when all of them are valid.
    Writing many small prims stays fast; the slow per-prim check runs only to name
    the culprit."""
    if not skeletons:
        return True
    points, radius, weight = (_concat(skeletons, f) for f in ("points", "radius", "weight"))
    sizes = np.array(
        [(sk.points.shape[0], sk.radius.size, sk.weight.size, sk.counts.sum()) for sk in skeletons]
    )
    counts = _concat(skeletons, "counts")
    return bool(
        (sizes == sizes[:, :1]).all()
        and (counts.size == 0 or counts.min() >= 1)
        and np.isfinite(points).all()
        and np.isfinite(weight).all()
        and np.isfinite(radius).all()
        and (radius.size == 0 or radius.min() > 0)
        and all(sk.threshold > 0 and sk.spline in SPLINES and sk.kernel in KERNELS for sk in skeletons)
    )


def _extents(skeletons: list[Skeletons]) -> np.ndarray:
    """points_extent of every prim at once: (prims, 2, 3)."""
    if not skeletons:
        return np.zeros((0, 2, 3))
    sizes = np.array([sk.points.shape[0] for sk in skeletons])
    points, radius = _concat(skeletons, "points").reshape(-1, 3), _concat(skeletons, "radius")
    if (sizes == 0).any() or radius.size != points.shape[0]:
        return np.stack([sk.extent() for sk in skeletons])
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    r = np.abs(radius)[:, None]
    lo = np.minimum.reduceat(points - r, starts, axis=0)
    hi = np.maximum.reduceat(points + r, starts, axis=0)
    return np.stack([lo, hi], axis=1)


def write_point_samples(
    layer: Sdf.Layer,
    path: str | Sdf.Path,
    times: Sequence[float],
    points: np.ndarray,
    radius: np.ndarray,
) -> None:
    """Author time-sampled ``points`` and ``extent`` for one skeleton prim.

    ``points`` is (T, N, 3) for the T ``times``; ``radius`` (N,) grows the extent.
    The prim spec is created as an ``over`` when the layer lacks it (a
    simulation layer over the groom).
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 3 or points.shape[0] != len(times) or points.shape[2] != 3:
        raise ValueError(f"points must be (T, N, 3) for {len(times)} times, got {points.shape}")
    if not np.isfinite(points).all():
        raise CelHairError("time-sampled points are not finite", file=layer.identifier, prim=str(path))
    with Sdf.ChangeBlock():
        spec = layer.GetPrimAtPath(Sdf.Path(path)) or Sdf.CreatePrimInLayer(layer, Sdf.Path(path))
        points_attr = attribute_spec(spec, "points", Sdf.ValueTypeNames.Point3fArray, None)
        extent_attr = attribute_spec(spec, "extent", Sdf.ValueTypeNames.Float3Array, None)
        for time, frame in zip(times, points, strict=True):
            layer.SetTimeSample(points_attr.path, float(time), vec3f_array(frame))
            layer.SetTimeSample(extent_attr.path, float(time), vec3f_array(points_extent(frame, radius)))
