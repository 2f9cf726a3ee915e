"""celhair:SkeletonChecker catches each defect it exists for, and clean stages pass."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, Vt

from celhair.schemas import BLOBBY_API, RADIUS, THRESHOLD, WEIGHT
from celhair.schemas.skeleton import Skeletons, write_skeletons
from celhair.schemas.validators import SKELETON_CHECKER, skeleton_findings, validate_stage
from celhair.usd_specs import define_prim_spec


def _stage_with_skeleton() -> Usd.Stage:
    layer = Sdf.Layer.CreateAnonymous("groom.usda")
    layer.defaultPrim = "Groom"
    layer.pseudoRoot.SetInfo("upAxis", "Z")
    layer.pseudoRoot.SetInfo("metersPerUnit", 1.0)
    define_prim_spec(layer, "/Groom", "Xform")
    n = 5
    points = np.stack([np.zeros(n), np.zeros(n), -np.linspace(0, 0.2, n)], axis=1)
    write_skeletons(layer, [Skeletons("/Groom/Wisp", points, [n], np.full(n, 0.01), np.ones(n), 0.4)])
    return Usd.Stage.Open(layer)


def _checker_messages(stage: Usd.Stage) -> list[str]:
    return [f.message for f in validate_stage(stage) if f.validator == SKELETON_CHECKER]


def test_clean_skeleton_has_no_findings():
    stage = _stage_with_skeleton()
    assert _checker_messages(stage) == []
    assert [f for f in validate_stage(stage) if f.severity == "error"] == []


def _break_radius_size(prim):
    prim.GetAttribute(RADIUS).Set(Vt.FloatArray([0.01] * 4))


def _break_interpolation(prim):
    UsdGeom.Primvar(prim.GetAttribute(WEIGHT)).SetInterpolation(UsdGeom.Tokens.constant)


def _negative_radius(prim):
    prim.GetAttribute(RADIUS).Set(Vt.FloatArray([0.01, 0.01, -0.01, 0.01, 0.01]))


def _nan_point(prim):
    points = np.array(prim.GetAttribute("points").Get())
    points[3, 1] = np.nan
    prim.GetAttribute("points").Set(Vt.Vec3fArray.FromNumpy(points))


def _nan_weight(prim):
    prim.GetAttribute(WEIGHT).Set(Vt.FloatArray([1, 1, float("nan"), 1, 1]))


def _zero_threshold(prim):
    prim.GetAttribute(THRESHOLD).Set(0.0)


def _no_extent(prim):
    prim.GetAttribute("extent").Clear()


def _counts_mismatch(prim):
    prim.GetAttribute("curveVertexCounts").Set(Vt.IntArray([4]))


def _nan_time_sample(prim):
    points = np.array(prim.GetAttribute("points").Get())
    prim.GetAttribute("points").Set(Vt.Vec3fArray.FromNumpy(points), 1.0)
    points[0, 0] = np.inf
    prim.GetAttribute("points").Set(Vt.Vec3fArray.FromNumpy(points), 2.0)
    prim.GetAttribute("extent").Set(prim.GetAttribute("extent").Get(), 1.0)


@pytest.mark.parametrize(
    ("defect", "expected"),
    [
        (_break_radius_size, "has 4 values for 5 points"),
        (_break_interpolation, "constant interpolation"),
        (_negative_radius, "is not positive"),
        (_nan_point, "point 3 is not finite"),
        (_nan_weight, "primvars:celhair:weight[2] is not finite"),
        (_zero_threshold, "is not a positive number"),
        (_no_extent, "extent is not authored"),
        (_counts_mismatch, "sums to 4 but there are 5 points"),
        (_nan_time_sample, "point 0 is not finite (NaN or infinity) at time 2"),
    ],
)
def test_each_defect_is_caught(defect, expected):
    stage = _stage_with_skeleton()
    defect(stage.GetPrimAtPath("/Groom/Wisp"))
    messages = _checker_messages(stage)
    assert any(expected in m for m in messages), messages
    errors = [f for f in validate_stage(stage) if f.severity == "error" and f.validator == SKELETON_CHECKER]
    assert errors and all(f.prim == "/Groom/Wisp" for f in errors)


def test_api_authored_on_a_mesh_is_reported():
    stage = _stage_with_skeleton()
    mesh = UsdGeom.Mesh.Define(stage, "/Groom/Mesh").GetPrim()
    mesh.SetMetadata("apiSchemas", Sdf.TokenListOp.Create(prependedItems=[BLOBBY_API]))
    assert any("only applies to BasisCurves" in m for m in skeleton_findings(mesh))
