"""The CelHairToon material: its Sdr definition matches the model, the examples
carry one bound to the hair, and stages using it pass every USD validator."""

from __future__ import annotations

import dataclasses

from pxr import Sdr

from celhair.fileio import open_stage
from celhair.render.toon import ToonMaterial, bound_toon_material
from celhair.schemas.validators import validate_stage
from tests.conftest import assert_stage_valid
from tests.render.stages import straight, write_stage


def test_sdr_definition_matches_the_model():
    node = Sdr.Registry().GetShaderNodeByIdentifier("CelHairToon")
    assert node is not None
    fields = {f.name for f in dataclasses.fields(ToonMaterial)} - {"path"}
    assert set(node.GetShaderInputNames()) == fields
    default = ToonMaterial()
    for name in fields:
        value = node.GetShaderInput(name).GetDefaultValue()
        expected = getattr(default, name)
        if isinstance(expected, tuple):
            assert tuple(round(v, 6) for v in value) == tuple(round(v, 6) for v in expected), name
        else:
            assert round(float(value), 6) == round(float(expected), 6), name


def test_examples_bind_a_toon_material_and_validate(examples_dir):
    for name, prim in (
        ("side-tail", "/Character/Head/Hair/SideTail"),
        ("split-merge", "/Character/Head/Hair/Wisp"),
    ):
        for layer in ("groom.usda", "shot.usda"):
            assert_stage_valid(examples_dir / name / layer)
        stage = open_stage(examples_dir / name / "shot.usda")
        material = bound_toon_material(stage.GetPrimAtPath(prim))
        assert material is not None and material.path == "/Character/Looks/HairToon"
        assert abs(material.t_specular - 0.9) < 1e-6


def test_a_wrongly_typed_input_fails_validation(tmp_path):
    path = write_stage(tmp_path / "s.usda", [straight(0.0, 0.02, 1.0)], 0.35, material=ToonMaterial())
    assert_stage_valid(path)
    text = (
        path.read_text()
        .replace("color3f inputs:c_shade", "string inputs:c_shade")
        .replace("inputs:c_shade = (0.3, 0.14, 0.09)", 'inputs:c_shade = "brown"')
    )
    assert 'string inputs:c_shade = "brown"' in text
    path.write_text(text)
    findings = [f for f in validate_stage(open_stage(path)) if f.severity == "error"]
    assert any("ShaderSdrCompliance" in f.validator for f in findings), findings


def test_the_toon_values_that_reach_cpp_are_the_shader_definitions(tmp_path):
    """A CelHairToon shader that authors no input renders with shaderDefs.usda's defaults."""
    from types import SimpleNamespace

    import numpy as np
    from pxr import Usd, UsdShade

    from celhair.render.colour import ColourPipeline
    from celhair.render.renderer import core_materials
    from celhair.render.toon import read_toon_material

    stage = Usd.Stage.CreateInMemory()
    material = UsdShade.Material.Define(stage, "/Looks/Bare")
    shader = UsdShade.Shader.Define(stage, "/Looks/Bare/Toon")
    shader.CreateIdAttr("CelHairToon")
    material.CreateSurfaceOutput("celhair").ConnectToSource(shader.ConnectableAPI(), "surface")
    colour = ColourPipeline()
    (value,) = core_materials(SimpleNamespace(materials=[read_toon_material(material)]), colour)
    node = Sdr.Registry().GetShaderNodeByIdentifier("CelHairToon")
    for name in ("t_specular", "t_diffuse"):
        assert getattr(value, name) == np.float32(node.GetShaderInput(name).GetDefaultValue()), name
    for name in ("c_specular", "c_diffuse", "c_shade"):
        srgb = np.array(node.GetShaderInput(name).GetDefaultValue(), np.float32)
        np.testing.assert_array_equal(getattr(value, name), colour.to_linear(srgb), err_msg=name)
