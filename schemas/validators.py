"""celhair's validators, registered with UsdValidation beside USD's own.

``celhair:SkeletonChecker`` checks every prim with CelHairBlobbyAPI: it is a
BasisCurves, primvar sizes match the vertex count, radius and weight have vertex
interpolation, radius > 0, weight and points finite (every time sample), the
threshold > 0, and extent is authored. ``celhair validate FILE...`` runs it with
every other registered USD validator (stage metadata, encapsulation, attribute
types, ...); :func:`validate_stage` is the same from Python.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pxr import Usd, UsdGeom, UsdValidation

from celhair.schemas import BLOBBY_API, KERNEL, RADIUS, SPLINE, THRESHOLD, WEIGHT

SKELETON_CHECKER = "celhair:SkeletonChecker"
_MAX_SAMPLES_CHECKED = 10_000


@dataclasses.dataclass(frozen=True)
class Finding:
    """One problem found by a validator."""

    validator: str
    severity: str  # "error" or "warning"
    prim: str
    message: str

    def line(self, file: str) -> str:
        where = f"{file}: {self.prim}" if self.prim else file
        return f"{where}: {self.severity}: {self.message} [{self.validator}]"


def _values(attr: Usd.Attribute, time: Usd.TimeCode) -> np.ndarray | None:
    if not attr or not attr.HasAuthoredValue():
        return None
    value = (
        UsdGeom.Primvar(attr).ComputeFlattened(time) if UsdGeom.Primvar.IsPrimvar(attr) else attr.Get(time)
    )
    return None if value is None else np.asarray(value, dtype=np.float64)


def _sample_times(attr: Usd.Attribute) -> list[Usd.TimeCode]:
    samples = attr.GetTimeSamples() if attr else []
    return [Usd.TimeCode(t) for t in samples[:_MAX_SAMPLES_CHECKED]] or [Usd.TimeCode.Default()]


def skeleton_findings(prim: Usd.Prim) -> list[str]:
    """Problems with one skeleton prim, as messages (empty when clean)."""
    from celhair.schemas.skeleton import skeleton_problems

    if not UsdGeom.BasisCurves(prim):
        return [
            f"{BLOBBY_API} is applied to a {prim.GetTypeName() or 'typeless prim'}; "
            "it only applies to BasisCurves"
        ]
    out: list[str] = []
    curves = UsdGeom.BasisCurves(prim)
    points_attr = curves.GetPointsAttr()
    extent_attr = curves.GetExtentAttr()
    if not extent_attr.HasAuthoredValue():
        out.append("extent is not authored; author the bounds of the points grown by their radius")
    for name in (RADIUS, WEIGHT):
        attr = prim.GetAttribute(name)
        if attr and attr.HasAuthoredValue():
            interp = UsdGeom.Primvar(attr).GetInterpolation()
            if interp != UsdGeom.Tokens.vertex:
                out.append(f"{name} has {interp} interpolation; author interpolation = vertex")
    threshold = prim.GetAttribute(THRESHOLD).Get()
    spline = prim.GetAttribute(SPLINE).Get()
    kernel = prim.GetAttribute(KERNEL).Get()
    seen: set[str] = set()
    for time in _sample_times(points_attr):
        points = _values(points_attr, time)
        counts = _values(curves.GetCurveVertexCountsAttr(), time)
        problems = skeleton_problems(
            np.zeros((0, 3)) if points is None else points,
            np.zeros(0) if counts is None else counts,
            _values(prim.GetAttribute(RADIUS), time),
            _values(prim.GetAttribute(WEIGHT), time),
            threshold,
            spline,
            kernel,
        )
        for what, fix in problems:
            at = "" if time.IsDefault() else f" at time {time.GetValue():g}"
            key = what
            if key not in seen:
                seen.add(key)
                out.append(f"{what}{at}; {fix}")
    if extent_attr.HasAuthoredValue() and points_attr.GetNumTimeSamples() > 0:
        if extent_attr.GetNumTimeSamples() == 0:
            out.append("points are time-sampled but extent is not; author extent at every points sample")
    return out


def collider_findings(prim: Usd.Prim) -> list[str]:
    """Problems of a Sphere or Capsule collider (CollisionAPI): its radius (and a
    capsule's height) must be finite and above zero at every sample."""
    from pxr import UsdPhysics

    if not prim.HasAPI(UsdPhysics.CollisionAPI) or not (
        prim.IsA(UsdGeom.Sphere) or prim.IsA(UsdGeom.Capsule)
    ):
        return []
    out = []
    for name in ("radius", "height") if prim.IsA(UsdGeom.Capsule) else ("radius",):
        attr = prim.GetAttribute(name)
        for time in _sample_times(attr):
            value = attr.Get(time)
            if value is None or not (math.isfinite(float(value)) and float(value) > 0):
                at = "" if time.IsDefault() else f" at time {time.GetValue():g}"
                out.append(f"collider {name} is {value}{at}; author a {name} greater than zero")
                break
    return out


def xform_findings(prim: Usd.Prim) -> list[str]:
    """A transform op with a non-finite value at any sample (a NaN head transform)."""
    if not prim.IsA(UsdGeom.Xformable):
        return []
    for op in UsdGeom.Xformable(prim).GetOrderedXformOps():
        attr = op.GetAttr()
        for time in _sample_times(attr):
            value = attr.Get(time)
            if value is not None and not np.isfinite(np.asarray(value, dtype=np.float64)).all():
                at = "" if time.IsDefault() else f" at time {time.GetValue():g}"
                return [f"{attr.GetName()} is not finite{at}; author finite transform values"]
    return []


def _skeleton_checker(prim: Usd.Prim, time_range) -> list:
    site = UsdValidation.ValidationErrorSite(prim.GetStage(), prim.GetPath())
    messages = collider_findings(prim) + xform_findings(prim)
    if BLOBBY_API in prim.GetAppliedSchemas():
        messages += skeleton_findings(prim)
    return [
        UsdValidation.ValidationError(
            name="InvalidSkeleton",
            errorType=UsdValidation.ValidationErrorType.Error,
            errorSites=[site],
            errorMessage=message,
        )
        for message in messages
    ]


def register() -> None:
    """Register celhair's validators with the UsdValidation registry (idempotent)."""
    registry = UsdValidation.ValidationRegistry()
    if registry.HasValidator(SKELETON_CHECKER):
        return
    metadata = UsdValidation.ValidatorMetadata(
        name=SKELETON_CHECKER,
        doc=__doc__.split("\n\n")[1].replace("\n", " "),
        keywords=["celhair"],
        schemaTypes=[],
        isSuite=False,
    )
    registry.RegisterPrimValidator(metadata, _skeleton_checker, [])


def _severity(error) -> str:
    kind = error.GetType()
    if kind == UsdValidation.ValidationErrorType.Error:
        return "error"
    if kind == UsdValidation.ValidationErrorType.Warn:
        return "warning"
    return "info"


def validate_stage(stage: Usd.Stage) -> list[Finding]:
    """Run every registered USD validator, celhair's included, over the stage."""
    register()
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    context = UsdValidation.ValidationContext(validators)
    findings = []
    for error in context.Validate(stage):
        validator = error.GetValidator()
        name = validator.GetMetadata().name if validator else str(error.GetName())
        prims = [str(site.GetPrim().GetPath()) for site in error.GetSites() if site.IsPrim()]
        findings.append(Finding(name, _severity(error), prims[0] if prims else "", error.GetMessage()))
    return findings
