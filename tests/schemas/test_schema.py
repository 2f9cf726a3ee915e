"""The CelHair schema as USD sees it: registry, docs, apply rules, fallbacks, and the
generated files staying in step with schema.usda."""

from __future__ import annotations

from pxr import Sdf, Usd, UsdGeom

from celhair.schemas import BLOBBY_API, KERNEL, PLUGIN_DIR, RADIUS, SPLINE, THRESHOLD, WEIGHT, generate

PROPERTIES = (RADIUS, WEIGHT, THRESHOLD, KERNEL, SPLINE)


def test_registry_knows_the_api_and_its_documented_properties():
    definition = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(BLOBBY_API)
    assert definition is not None
    assert sorted(definition.GetPropertyNames()) == sorted(PROPERTIES)
    for name in PROPERTIES:
        prop = definition.GetPropertyDefinition(name)
        brief = prop.GetDocumentation()
        assert len(brief) > 20, f"{name} has no usable documentation: {brief!r}"
    assert "BasisCurves" in definition.GetDocumentation()
    assert Usd.SchemaRegistry.GetSchemaKind(BLOBBY_API) == Usd.SchemaKind.SingleApplyAPI


def test_source_schema_documents_every_class_and_property():
    layer = Sdf.Layer.FindOrOpen(str(PLUGIN_DIR / "schema.usda"))
    cls = layer.GetPrimAtPath(f"/{BLOBBY_API}")
    assert len(cls.documentation) > 100
    assert sorted(cls.properties.keys()) == sorted(PROPERTIES)
    for prop in cls.properties:
        assert len(prop.documentation) > 60, f"{prop.name} lacks a doc"


def test_apply_has_and_can_apply():
    stage = Usd.Stage.CreateInMemory()
    curves = UsdGeom.BasisCurves.Define(stage, "/Hair").GetPrim()
    mesh = UsdGeom.Mesh.Define(stage, "/Mesh").GetPrim()
    assert curves.CanApplyAPI(BLOBBY_API)
    refused = mesh.CanApplyAPI(BLOBBY_API)
    assert not refused and "BasisCurves" in refused.whyNot
    assert not curves.HasAPI(BLOBBY_API)
    assert curves.ApplyAPI(BLOBBY_API)
    assert curves.HasAPI(BLOBBY_API)


def test_fallback_values_and_allowed_tokens():
    stage = Usd.Stage.CreateInMemory()
    prim = UsdGeom.BasisCurves.Define(stage, "/Hair").GetPrim()
    prim.ApplyAPI(BLOBBY_API)
    assert prim.GetAttribute(THRESHOLD).Get() == 0.5
    assert prim.GetAttribute(KERNEL).Get() == "piecewiseQuadratic"
    assert prim.GetAttribute(SPLINE).Get() == "naturalCubic"
    assert list(prim.GetAttribute(SPLINE).GetMetadata("allowedTokens")) == [
        "naturalCubic",
        "catmullRom",
        "linear",
    ]
    assert "piecewiseQuadratic" in prim.GetAttribute(KERNEL).GetMetadata("allowedTokens")
    assert prim.GetAttribute(RADIUS).GetMetadata("interpolation") == "vertex"
    assert prim.GetAttribute(THRESHOLD).GetVariability() == Sdf.VariabilityUniform
    # Fallbacks live in the schema, not in files: nothing is authored by applying.
    assert not prim.GetAttribute(THRESHOLD).HasAuthoredValue()


def test_generated_files_match_a_regeneration():
    assert generate.main(["--check"]) == 0
