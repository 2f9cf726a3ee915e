"""BasisCurves prims of another USD stage, as skeletons.

Every ``BasisCurves`` prim keeps its points and curve counts; radius is
``widths / 2`` for constant, uniform, varying and vertex widths (varying values
sit at segment boundaries and are spread to the vertices between them
linearly); widths of zero or less become 1e-3 of the prim's largest radius,
because a skeleton radius must be positive. A prim without widths gets the
spacing default (:mod:`celhair.importers.spacing`). Linear curves keep
``celhair:spline = "linear"``; cubic ones get the default natural cubic spline
through their points. Each prim's local-to-world transform in the source stage
becomes the skeleton prim's ``xformOp:transform``, so nothing moves; the source
stage's ``upAxis`` and ``metersPerUnit`` are the source frame and units.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom

from celhair.errors import CelHairError
from celhair.fileio import open_stage
from celhair.importers.strands import Strands

ZERO_WIDTH_FLOOR = 1e-3


@dataclasses.dataclass
class SourceCurves:
    """One source BasisCurves prim: path, strands, spline token and local-to-world."""

    path: str
    strands: Strands
    spline: str
    local_to_world: np.ndarray


@dataclasses.dataclass
class CurvesStage:
    prims: list[SourceCurves]
    up_axis: str
    meters_per_unit: float


def _varying_layout(
    counts: np.ndarray, curve_type: str, basis: str, wrap: str
) -> tuple[np.ndarray, int, int]:
    """(varying values per curve, vertex step, vertex of the first value)."""
    if curve_type == UsdGeom.Tokens.linear:
        return counts.copy(), 1, 0
    step = 3 if basis == UsdGeom.Tokens.bezier else 1
    if wrap == UsdGeom.Tokens.periodic:
        return counts // step, step, 0
    if wrap == UsdGeom.Tokens.pinned and step == 1:  # pinned changes nothing for Bezier
        return (counts - 1) // step + 1, step, 0
    segments = (counts - 4) // step + 1
    return np.maximum(segments, 0) + 1, step, 0 if step == 3 else 1


def vertex_radius(curves: UsdGeom.BasisCurves, counts: np.ndarray, time: Usd.TimeCode) -> np.ndarray | None:
    """widths / 2 spread to one value per vertex, or None without widths."""
    widths = curves.GetWidthsAttr().Get(time)
    if widths is None or len(widths) == 0:
        return None
    widths = np.asarray(widths, dtype=np.float64)
    n = int(counts.sum())
    interp = curves.GetWidthsInterpolation()
    prim = str(curves.GetPath())
    if interp == UsdGeom.Tokens.constant:
        per_vertex = np.full(n, widths[0])
    elif interp == UsdGeom.Tokens.uniform:
        if widths.size != counts.size:
            raise CelHairError(f"uniform widths has {widths.size} values for {counts.size} curves", prim=prim)
        per_vertex = np.repeat(widths, counts)
    elif interp in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.faceVarying):
        if widths.size != n:
            raise CelHairError(f"vertex widths has {widths.size} values for {n} points", prim=prim)
        per_vertex = widths
    else:  # varying
        curve_type = curves.GetTypeAttr().Get() or UsdGeom.Tokens.cubic
        basis = curves.GetBasisAttr().Get() or UsdGeom.Tokens.bezier
        wrap = curves.GetWrapAttr().Get() or UsdGeom.Tokens.nonperiodic
        sizes, step, first = _varying_layout(counts, curve_type, basis, wrap)
        if int(sizes.sum()) != widths.size:
            raise CelHairError(
                f"varying widths has {widths.size} values, the curves need {int(sizes.sum())}",
                prim=prim,
                fix="author one width per segment boundary",
            )
        starts = np.repeat(np.cumsum(sizes) - sizes, counts)
        last = np.repeat(sizes - 1, counts)
        within = np.arange(n) - np.repeat(np.cumsum(counts) - counts, counts)
        u = np.clip((within - first) / step, 0.0, last.astype(np.float64))
        lo = np.floor(u).astype(np.int64)
        hi = np.minimum(lo + 1, last)
        t = u - lo
        per_vertex = (1 - t) * widths[starts + lo] + t * widths[starts + hi]
    radius = per_vertex / 2.0
    top = float(radius.max()) if radius.size else 0.0
    if top <= 0:
        return None
    return np.where(radius > 0, radius, ZERO_WIDTH_FLOOR * top)


def read_curves_stage(path: str | Path) -> CurvesStage:
    """Every BasisCurves prim of the stage at ``path``, at its earliest time."""
    stage = open_stage(path)
    time = Usd.TimeCode.EarliestTime()
    cache = UsdGeom.XformCache(time)
    prims = []
    for prim in stage.Traverse():
        curves = UsdGeom.BasisCurves(prim)
        if not curves:
            continue
        points = curves.GetPointsAttr().Get(time)
        counts = curves.GetCurveVertexCountsAttr().Get(time)
        if not points or not counts:
            continue
        points = np.asarray(points, dtype=np.float64)
        counts = np.asarray(counts, dtype=np.int64)
        if int(counts.sum()) != points.shape[0] or counts.min() < 1:
            raise CelHairError(
                f"curveVertexCounts sums to {int(counts.sum())} for {points.shape[0]} points",
                file=path,
                prim=str(prim.GetPath()),
                fix="fix the source curves",
            )
        try:
            radius = vertex_radius(curves, counts, time)
        except CelHairError as exc:
            raise exc.located(file=path) from None
        attributes = {} if radius is None else {"radius": radius}
        spline = "linear" if curves.GetTypeAttr().Get() == UsdGeom.Tokens.linear else "naturalCubic"
        matrix = np.array(cache.GetLocalToWorldTransform(prim), dtype=np.float64)
        prims.append(SourceCurves(str(prim.GetPath()), Strands(points, counts, attributes), spline, matrix))
    if not prims:
        raise CelHairError(
            "the stage has no BasisCurves prim with points", file=path, fix="pass a stage with curves"
        )
    up = str(UsdGeom.GetStageUpAxis(stage)).lower()
    return CurvesStage(prims, up, float(UsdGeom.GetStageMetersPerUnit(stage)))
