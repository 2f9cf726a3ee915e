"""CelHairToon: the paper's cel shading of hair (section 7.2, eqs. 18-26) as a
UsdShade material, plus outlines.

The shading itself runs in C++ (``render/cpp/toon_shading.hpp``); this file is
the material model: its parameters, defaults and how they are read from USD.

Parameters (inputs of a Shader with ``info:id = "CelHairToon"``, defined for
USD's shader registry in ``schemas/shaderDefs.usda``, whose defaults are the ones
used here and passed to C++):

=================  ========  ===================  ==========================================
input              type      default              meaning
=================  ========  ===================  ==========================================
t_specular         float     0.95                 highlight where I_specular > t (eq. 25)
t_diffuse          float     0.3                  lit where I_diffuse > t, else shade (26)
c_specular         color3f   (0.4, 0.38, 0.35)    highlight colour, sRGB, added (eq. 24)
c_diffuse          color3f   (0.55, 0.3, 0.18)    lit colour, sRGB
c_shade            color3f   (0.3, 0.14, 0.09)    shade colour, sRGB
outline            bool      true                 draw outlines for this material
outline_width      float     1.5                  pixels
outline_color      color3f   (0.1, 0.05, 0.04)    sRGB
=================  ========  ===================  ==========================================

Minimal USD: a material bound to the hair (or to an ancestor of it)::

    def Xform "Hair" (prepend apiSchemas = ["MaterialBindingAPI"]) {
        rel material:binding = </Character/Looks/HairToon>
    }
    def Material "HairToon" {
        token outputs:celhair:surface.connect = </Character/Looks/HairToon/Toon.outputs:surface>
        token outputs:surface.connect = </Character/Looks/HairToon/Preview.outputs:surface>
        def Shader "Toon" {
            uniform token info:id = "CelHairToon"
            float inputs:t_specular = 0.95
            color3f inputs:c_diffuse = (0.55, 0.3, 0.18)
            token outputs:surface
        }
        def Shader "Preview" {
            uniform token info:id = "UsdPreviewSurface"
            color3f inputs:diffuseColor = (0.262, 0.073, 0.027)
            token outputs:surface
        }
    }

Beside the CelHairToon network, every material carries a ``UsdPreviewSurface``
(``Preview``, diffuseColor = c_diffuse in linear Rec.709) on the universal
``outputs:surface``, so usdview/Storm, Blender and any Hydra renderer show the
hair's colour; the same colour is the ``primvars:displayColor`` of the hair
(:func:`preview_color`).

Prims without a CelHairToon material (the head sphere, meshes) are toon-shaded
from their ``primvars:displayColor``: c_diffuse = displayColor, c_shade = 0.6 x
displayColor, no highlight.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, Vt

from celhair.errors import CelHairError
from celhair.schemas.shader_defs import TOON_SHADER_ID, input_defaults

RENDER_CONTEXT = "celhair"
PREVIEW_SHADER = "Preview"

COLOUR_INPUTS = ("c_specular", "c_diffuse", "c_shade", "outline_color")
FLOAT_INPUTS = ("t_specular", "t_diffuse", "outline_width")
DEFAULTS = input_defaults(TOON_SHADER_ID)  # the shader definition's, the one source


@dataclasses.dataclass(frozen=True)
class ToonMaterial:
    """The five parameters of the paper's toon shading plus outline settings.
    Colours are sRGB-encoded as authored."""

    t_specular: float = DEFAULTS["t_specular"]
    t_diffuse: float = DEFAULTS["t_diffuse"]
    c_specular: tuple[float, float, float] = DEFAULTS["c_specular"]
    c_diffuse: tuple[float, float, float] = DEFAULTS["c_diffuse"]
    c_shade: tuple[float, float, float] = DEFAULTS["c_shade"]
    outline: bool = DEFAULTS["outline"]
    outline_width: float = DEFAULTS["outline_width"]
    outline_color: tuple[float, float, float] = DEFAULTS["outline_color"]
    path: str = ""  # the material prim it came from, "" for a default

    @classmethod
    def from_display_color(cls, color: tuple[float, float, float], path: str = "") -> ToonMaterial:
        """The toon look of a prim with no CelHairToon material: two tones of its colour."""
        c = tuple(float(v) for v in color)
        return cls(
            t_specular=1.0,  # I_specular never exceeds 1: no highlight
            c_specular=(0.0, 0.0, 0.0),
            c_diffuse=c,
            c_shade=tuple(0.6 * v for v in c),
            path=path,
        )


def toon_shader(material: UsdShade.Material) -> UsdShade.Shader | None:
    """The CelHairToon shader a material uses: its celhair surface output's source,
    else the first CelHairToon shader inside it."""
    output = material.GetSurfaceOutput(RENDER_CONTEXT)
    if output:
        for source in output.GetConnectedSources()[0]:
            shader = UsdShade.Shader(source.source.GetPrim())
            if shader and shader.GetShaderId() == TOON_SHADER_ID:
                return shader
    for prim in Usd.PrimRange(material.GetPrim()):
        shader = UsdShade.Shader(prim)
        if shader and shader.GetShaderId() == TOON_SHADER_ID:
            return shader
    return None


def _input_value(shader: UsdShade.Shader, name: str, default, file: str | None):
    """An input's value (following connections to other inputs), type-checked."""
    shader_input = shader.GetInput(name)
    if not shader_input:
        return default
    attrs = shader_input.GetValueProducingAttributes()
    attr = attrs[0] if attrs else shader_input.GetAttr()
    value = attr.Get()
    if value is None:
        return default
    where = dict(file=file, prim=str(shader.GetPath()))
    if name == "outline":
        if not isinstance(value, bool):
            raise CelHairError(
                f"inputs:{name} is {attr.GetTypeName()}, not bool", **where, fix=f"author bool inputs:{name}"
            )
        return value
    if name in COLOUR_INPUTS:
        try:
            rgb = tuple(float(v) for v in value)
        except TypeError:
            rgb = ()
        if len(rgb) != 3 or not all(math.isfinite(v) and v >= 0.0 for v in rgb):
            raise CelHairError(
                f"inputs:{name} = {value!r} is not a colour of three finite values >= 0",
                **where,
                fix=f"author color3f inputs:{name} = (r, g, b) in sRGB",
            )
        return rgb
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CelHairError(
            f"inputs:{name} is {attr.GetTypeName()}, not float", **where, fix=f"author float inputs:{name}"
        )
    value = float(value)
    if not math.isfinite(value) or (name == "outline_width" and value <= 0.0):
        raise CelHairError(
            f"inputs:{name} = {value} is not valid", **where, fix="author a finite value (outline_width > 0)"
        )
    return value


def read_toon_material(material: UsdShade.Material, file: str | None = None) -> ToonMaterial:
    """The ToonMaterial of a UsdShade.Material; raise a CelHairError when it has no
    CelHairToon shader or an input has the wrong type or value."""
    shader = toon_shader(material)
    if shader is None:
        raise CelHairError(
            f"material has no Shader with info:id = {TOON_SHADER_ID!r}",
            file=file,
            prim=str(material.GetPath()),
            fix=f'add a Shader with uniform token info:id = "{TOON_SHADER_ID}" and connect '
            f"outputs:{RENDER_CONTEXT}:surface to it",
        )
    default = ToonMaterial()
    values = {
        f.name: _input_value(shader, f.name, getattr(default, f.name), file)
        for f in dataclasses.fields(ToonMaterial)
        if f.name != "path"
    }
    return ToonMaterial(**values, path=str(material.GetPath()))


def bound_toon_material(prim: Usd.Prim, file: str | None = None) -> ToonMaterial | None:
    """The CelHairToon material bound to ``prim`` (directly or on an ancestor), or
    None when no material is bound."""
    material, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    if not material:
        return None
    return read_toon_material(material, file)


def display_color(prim: Usd.Prim, time: Usd.TimeCode) -> tuple[float, float, float]:
    """A gprim's constant displayColor (the mean of its values), mid grey when unset."""
    primvar = UsdGeom.PrimvarsAPI(prim).GetPrimvar("displayColor")
    value = primvar.ComputeFlattened(time) if primvar and primvar.HasValue() else None
    if value is None or len(value) == 0:
        return (0.5, 0.5, 0.5)
    return tuple(float(v) for v in np.asarray(value, dtype=np.float64).reshape(-1, 3).mean(axis=0))


def preview_color(material: ToonMaterial) -> tuple[float, float, float]:
    """The material's colour for tools without celhair: c_diffuse in linear Rec.709."""
    from celhair.render.colour import srgb_to_linear

    return tuple(float(v) for v in srgb_to_linear(material.c_diffuse))


def author_display_color(layer: Sdf.Layer, path: str | Sdf.Path, rgb) -> None:
    """A constant ``primvars:displayColor`` on the prim spec at ``path``."""
    from celhair.usd_specs import attribute_spec

    value = Vt.Vec3fArray([Gf.Vec3f(*(float(v) for v in rgb))])
    attribute_spec(
        layer.GetPrimAtPath(path),
        "primvars:displayColor",
        Sdf.ValueTypeNames.Color3fArray,
        value,
        interpolation=UsdGeom.Tokens.constant,
    )


def author_toon_material(layer: Sdf.Layer, path: str, material: ToonMaterial = ToonMaterial()) -> None:
    """Author a Material with a CelHairToon shader and a UsdPreviewSurface fallback at
    ``path`` in ``layer`` (Sdf specs). Its parent prim must already be defined (a
    ``def``), else the material is only an over."""
    from celhair.usd_specs import define_prim_spec

    with Sdf.ChangeBlock():
        mat = define_prim_spec(layer, path, "Material")
        shader_path = f"{path}/Toon"
        shader = define_prim_spec(layer, shader_path, "Shader")
        info = Sdf.AttributeSpec(shader, "info:id", Sdf.ValueTypeNames.Token, Sdf.VariabilityUniform)
        info.default = TOON_SHADER_ID
        for field in dataclasses.fields(ToonMaterial):
            if field.name == "path":
                continue
            value = getattr(material, field.name)
            if field.name == "outline":
                type_name = Sdf.ValueTypeNames.Bool
            elif field.name in COLOUR_INPUTS:
                type_name = Sdf.ValueTypeNames.Color3f
            else:
                type_name = Sdf.ValueTypeNames.Float
            Sdf.AttributeSpec(shader, f"inputs:{field.name}", type_name).default = value
        Sdf.AttributeSpec(shader, "outputs:surface", Sdf.ValueTypeNames.Token)
        out = Sdf.AttributeSpec(mat, f"outputs:{RENDER_CONTEXT}:surface", Sdf.ValueTypeNames.Token)
        out.connectionPathList.Prepend(Sdf.Path(f"{shader_path}.outputs:surface"))
        # The fallback every other renderer reads: the universal surface output.
        preview_path = f"{path}/{PREVIEW_SHADER}"
        preview = define_prim_spec(layer, preview_path, "Shader")
        info = Sdf.AttributeSpec(preview, "info:id", Sdf.ValueTypeNames.Token, Sdf.VariabilityUniform)
        info.default = "UsdPreviewSurface"
        diffuse = Sdf.AttributeSpec(preview, "inputs:diffuseColor", Sdf.ValueTypeNames.Color3f)
        diffuse.default = Gf.Vec3f(*preview_color(material))
        Sdf.AttributeSpec(preview, "inputs:roughness", Sdf.ValueTypeNames.Float).default = 0.8
        Sdf.AttributeSpec(preview, "outputs:surface", Sdf.ValueTypeNames.Token)
        out = Sdf.AttributeSpec(mat, "outputs:surface", Sdf.ValueTypeNames.Token)
        out.connectionPathList.Prepend(Sdf.Path(f"{preview_path}.outputs:surface"))


def author_binding(layer: Sdf.Layer, prim_path: str, material_path: str) -> None:
    """Bind ``material_path`` to ``prim_path`` in ``layer`` (applies MaterialBindingAPI)."""
    spec = layer.GetPrimAtPath(prim_path) or Sdf.CreatePrimInLayer(layer, prim_path)
    with Sdf.ChangeBlock():
        schemas = spec.GetInfo("apiSchemas")
        items = list(schemas.prependedItems) if schemas else []
        if "MaterialBindingAPI" not in items:
            items.append("MaterialBindingAPI")
        spec.SetInfo("apiSchemas", Sdf.TokenListOp.Create(prependedItems=items))
        rel = Sdf.RelationshipSpec(spec, "material:binding", custom=False)
        rel.targetPathList.Prepend(Sdf.Path(material_path))
