"""The parts every example shares: a groom layer (a character with a head Xform,
a head sphere and a hair scope) and a shot layer that sublayers it and adds a
camera, a distant light, render settings and a left-right sway of the head.

Both are Z-up and in metres (``metersPerUnit = 1``). The head sways over 2 s at
24 fps: frames 1..49, translate x = A sin(2 pi t / 1 s) with a small roll.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from pxr import Gf, Sdf, UsdGeom, Vt

from celhair.usd_specs import attribute_spec, define_prim_spec

CHARACTER = "/Character"
HEAD = "/Character/Head"
SKULL = "/Character/Head/Skull"
HAIR = "/Character/Head/Hair"
CAMERA = "/Cameras/Main"
LIGHT = "/Lights/Key"
RENDER_SETTINGS = "/Render/Settings"
LOOKS = "/Character/Looks"
HAIR_MATERIAL = "/Character/Looks/HairToon"

HEAD_CENTRE = (0.0, 0.0, 1.55)  # metres, a standing character
HEAD_RADIUS = 0.1
FPS = 24.0
FIRST_FRAME, LAST_FRAME = 1, 49  # 2 s
SWAY_AMPLITUDE = 0.06  # metres
SWAY_PERIOD = 1.0  # seconds
ROLL_DEGREES = 6.0


def _xform_ops(spec: Sdf.PrimSpec, translate=(0.0, 0.0, 0.0), rotate=(0.0, 0.0, 0.0)) -> None:
    attribute_spec(spec, "xformOp:translate", Sdf.ValueTypeNames.Double3, Gf.Vec3d(*translate))
    attribute_spec(spec, "xformOp:rotateXYZ", Sdf.ValueTypeNames.Float3, Gf.Vec3f(*rotate))
    attribute_spec(
        spec,
        "xformOpOrder",
        Sdf.ValueTypeNames.TokenArray,
        Vt.TokenArray(["xformOp:translate", "xformOp:rotateXYZ"]),
        uniform=True,
    )


def _stage_metadata(layer: Sdf.Layer, doc: str) -> None:
    layer.documentation = doc
    layer.defaultPrim = CHARACTER.lstrip("/")
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.upAxis, UsdGeom.Tokens.z)
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.metersPerUnit, 1.0)


def new_groom_layer(identifier: str, doc: str) -> Sdf.Layer:
    """An anonymous groom layer with the character, head, skull sphere and hair Xform."""
    layer = Sdf.Layer.CreateAnonymous(identifier)
    _stage_metadata(layer, doc)
    with Sdf.ChangeBlock():
        character = define_prim_spec(layer, CHARACTER, "Xform")
        character.kind = "component"
        head = define_prim_spec(layer, HEAD, "Xform")
        _xform_ops(head, translate=HEAD_CENTRE)
        skull = define_prim_spec(layer, SKULL, "Sphere")
        attribute_spec(skull, "radius", Sdf.ValueTypeNames.Double, HEAD_RADIUS)
        r = HEAD_RADIUS
        attribute_spec(
            skull, "extent", Sdf.ValueTypeNames.Float3Array, Vt.Vec3fArray([(-r, -r, -r), (r, r, r)])
        )
        attribute_spec(
            skull,
            "primvars:displayColor",
            Sdf.ValueTypeNames.Color3fArray,
            Vt.Vec3fArray([(0.98, 0.85, 0.76)]),
        )
        define_prim_spec(layer, HAIR, "Xform")
    return layer


def add_hair_material(layer: Sdf.Layer, look: dict | None = None) -> None:
    """A CelHairToon material (the paper's toon shading, render/toon.py) bound to the
    hair Xform, so every skeleton prim under it renders with it. ``look``: ToonMaterial
    fields that differ from the examples' common look."""
    from celhair.render.toon import (
        ToonMaterial,
        author_binding,
        author_display_color,
        author_toon_material,
        preview_color,
    )

    define_prim_spec(layer, LOOKS, "Scope")
    values = {"t_specular": 0.9, "t_diffuse": 0.3, **(look or {})}
    material = ToonMaterial(**values)
    author_toon_material(layer, HAIR_MATERIAL, material)
    # The same colour as displayColor on every skeleton prim (variants included),
    # for tools that read neither material.
    curves = []
    layer.Traverse(HAIR, lambda path: curves.append(path) if _is_curves(layer, path) else None)
    with Sdf.ChangeBlock():
        for path in curves:
            author_display_color(layer, path, preview_color(material))
    author_binding(layer, HAIR, HAIR_MATERIAL)


def _is_curves(layer: Sdf.Layer, path: Sdf.Path) -> bool:
    if not path.IsPrimPath() and not path.IsPrimVariantSelectionPath():
        return False
    spec = layer.GetPrimAtPath(path)
    return bool(spec) and spec.typeName == "BasisCurves"


def sway(time_code: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Head (translate, rotateXYZ degrees) at a time code of the example shots."""
    t = (time_code - FIRST_FRAME) / FPS
    phase = math.sin(2.0 * math.pi * t / SWAY_PERIOD)
    x, y, z = HEAD_CENTRE
    return (x + SWAY_AMPLITUDE * phase, y, z), (0.0, -ROLL_DEGREES * phase, 0.0)


def _look_at_rotation(eye: np.ndarray, target: np.ndarray) -> Gf.Vec3f:
    """rotateXYZ angles (degrees) that point a camera's -Z from eye at target, Z up."""
    forward = target - eye
    forward = forward / np.linalg.norm(forward)
    # A USD camera looks down -Z with +Y up; rotateX(90) turns that into looking
    # along +Y with +Z up, then yaw about Z and pitch about X aim it.
    yaw = math.degrees(math.atan2(-forward[0], forward[1]))
    pitch = math.degrees(math.asin(max(-1.0, min(1.0, forward[2]))))
    return Gf.Vec3f(90.0 + pitch, 0.0, yaw)


def _define_camera(layer: Sdf.Layer, path: str, eye, target, resolution) -> None:
    eye = np.asarray(eye, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    camera = define_prim_spec(layer, path, "Camera")
    _xform_ops(camera, translate=tuple(eye), rotate=tuple(_look_at_rotation(eye, target)))
    attribute_spec(camera, "focalLength", Sdf.ValueTypeNames.Float, 50.0)
    attribute_spec(camera, "horizontalAperture", Sdf.ValueTypeNames.Float, 36.0)
    attribute_spec(camera, "verticalAperture", Sdf.ValueTypeNames.Float, 36.0 * resolution[1] / resolution[0])
    attribute_spec(camera, "clippingRange", Sdf.ValueTypeNames.Float2, Gf.Vec2f(0.05, 100.0))
    attribute_spec(camera, "projection", Sdf.ValueTypeNames.Token, "perspective", uniform=True)


def new_shot_layer(
    identifier: str,
    groom_file: str,
    doc: str,
    eye,
    target,
    resolution=(960, 540),
    *,
    motion: Callable[[float], tuple[tuple, tuple]] = sway,
    cameras: dict[str, tuple] | None = None,
    light_rotate: tuple[float, float, float] = (55.0, 0.0, 25.0),
) -> Sdf.Layer:
    """A shot layer sublayering ``groom_file`` with camera, light, settings and head
    motion (``motion(frame)`` = (translate, rotateXYZ degrees), the sway by default).
    ``cameras`` adds more cameras: {path: (eye, target)}; ``light_rotate`` turns the
    key light (rotateXYZ degrees: it shines along its -Z)."""
    layer = Sdf.Layer.CreateAnonymous(identifier)
    _stage_metadata(layer, doc)
    layer.subLayerPaths.append(groom_file)
    layer.startTimeCode = FIRST_FRAME
    layer.endTimeCode = LAST_FRAME
    layer.timeCodesPerSecond = FPS
    layer.framesPerSecond = FPS
    layer.pseudoRoot.SetInfo("renderSettingsPrimPath", RENDER_SETTINGS)
    with Sdf.ChangeBlock():
        define_prim_spec(layer, "/Cameras", "Scope")
        _define_camera(layer, CAMERA, eye, target, resolution)
        for path, (other_eye, other_target) in (cameras or {}).items():
            _define_camera(layer, path, other_eye, other_target, resolution)

        define_prim_spec(layer, "/Lights", "Scope")
        light = define_prim_spec(layer, LIGHT, "DistantLight")
        # A key light from the front, above and to the camera's right.
        _xform_ops(light, rotate=light_rotate)
        attribute_spec(light, "inputs:intensity", Sdf.ValueTypeNames.Float, 1.0)
        attribute_spec(light, "inputs:angle", Sdf.ValueTypeNames.Float, 0.53)

        define_prim_spec(layer, "/Render", "Scope")
        settings = define_prim_spec(layer, RENDER_SETTINGS, "RenderSettings")
        attribute_spec(settings, "resolution", Sdf.ValueTypeNames.Int2, Gf.Vec2i(*resolution), uniform=True)
        attribute_spec(settings, "pixelAspectRatio", Sdf.ValueTypeNames.Float, 1.0, uniform=True)
        rel = Sdf.RelationshipSpec(settings, "camera", custom=False, variability=Sdf.VariabilityUniform)
        rel.targetPathList.Prepend(Sdf.Path(CAMERA))

        head = Sdf.CreatePrimInLayer(layer, Sdf.Path(HEAD))  # an over of the groom's head
        translate = attribute_spec(head, "xformOp:translate", Sdf.ValueTypeNames.Double3, None)
        rotate = attribute_spec(head, "xformOp:rotateXYZ", Sdf.ValueTypeNames.Float3, None)
        for frame in range(FIRST_FRAME, LAST_FRAME + 1):
            tr, rot = motion(frame)
            layer.SetTimeSample(translate.path, float(frame), Gf.Vec3d(*tr))
            layer.SetTimeSample(rotate.path, float(frame), Gf.Vec3f(*rot))
    return layer
