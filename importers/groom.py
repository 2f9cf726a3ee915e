"""The imported groom layer: a character rooted at a head Xform, the skeleton
prims under its hair, and spring colliders beside them.

Layout written (``--up z``, a Y-up source)::

    #usda 1.0
    (defaultPrim = "Character"  metersPerUnit = 1  upAxis = "Z")
    def Xform "Character" (kind = "component") {
        def Xform "Head" {                      # xformOp:translate = head position, rotateXYZ = 0
            def Xform "Hair" {                  # xformOp:transform = source axes -> stage axes
                def BasisCurves "FrontHair" (prepend apiSchemas = ["CelHairBlobbyAPI"]) {...}
            }
            def Xform "Colliders" {             # the same axes change
                def Sphere "head_Armature_0" (prepend apiSchemas = ["PhysicsCollisionAPI"]) {
                    double radius = 0.15
                    double3 xformOp:translate = (0, 0.2, 0)
                }
            }
        }
    }

Skeleton points stay in the source's own axes and units, relative to the head
(a VRM's humanoid head bone; the origin for strand files and USD): the axes
change lives on ``Hair`` and ``Colliders`` so the source values survive
unchanged, and shot layers may animate the head's translate and rotateXYZ like
the examples'. Y up to Z up is a +90 degree turn about X.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Tf, UsdGeom, Vt

from celhair.fileio import export_layer
from celhair.importers.strands import Strands
from celhair.importers.vrm_springs import SPRING_PARAMETERS, Collider
from celhair.schemas import DEFAULT_THRESHOLD
from celhair.schemas.skeleton import Skeletons, write_skeletons
from celhair.usd_specs import attribute_spec, define_prim_spec, float_array, gf_matrix, vec3f_array

CHARACTER = "/Character"
HEAD = "/Character/Head"
HAIR = "/Character/Head/Hair"
COLLIDERS = "/Character/Head/Colliders"
COLLISION_API = "PhysicsCollisionAPI"
SPRING_PREFIX = "primvars:celhair:spring:"


@dataclasses.dataclass
class SkeletonPrim:
    """One skeleton prim to write: its name under Hair (``/`` for nesting), the
    strands and node parameters, and what it brings from its source."""

    name: str
    strands: Strands
    radius: np.ndarray
    weight: np.ndarray
    spline: str = "naturalCubic"
    transform: np.ndarray | None = None  # 4x4 row-vector, in Hair's frame
    spring_source: str | None = None
    colliders: list[int] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class Groom:
    prims: list[SkeletonPrim]
    colliders: list[Collider]
    head: np.ndarray  # source axes and units
    source_up: str
    up: str
    meters_per_unit: float
    doc: str
    threshold: float = DEFAULT_THRESHOLD


def up_matrix(source_up: str, up: str) -> np.ndarray:
    """3x3 row-vector map from source axes to stage axes."""
    if source_up == up:
        return np.eye(3)
    y_to_z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # (x, y, z) -> (x, -z, y)
    return y_to_z if (source_up, up) == ("y", "z") else y_to_z.T


def identifier(text: str) -> str:
    """A valid USD prim name from any text."""
    return Tf.MakeValidIdentifier(text.strip() or "Prim")


def _ops(spec: Sdf.PrimSpec, names: list[str]) -> None:
    attribute_spec(spec, "xformOpOrder", Sdf.ValueTypeNames.TokenArray, Vt.TokenArray(names), uniform=True)


def _matrix_op(spec: Sdf.PrimSpec, matrix: np.ndarray) -> None:
    attribute_spec(spec, "xformOp:transform", Sdf.ValueTypeNames.Matrix4d, gf_matrix(matrix))
    _ops(spec, ["xformOp:transform"])


def _axes_matrix(rotation: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rotation
    return m


def _capsule_frame(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-vector 4x4 placing a Z-axis capsule's centre midway from a to b."""
    axis = b - a
    z = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = x, np.cross(z, x), z
    m[3, :3] = (a + b) / 2
    return m


def _author_collider(layer: Sdf.Layer, path: str, collider: Collider, head: np.ndarray) -> None:
    r = float(collider.radius)
    api = Sdf.TokenListOp()
    api.prependedItems = [COLLISION_API]
    centre = collider.centre - head
    if collider.tail is None or np.linalg.norm(collider.tail - collider.centre) <= 0:
        spec = define_prim_spec(layer, path, "Sphere")
        spec.SetInfo("apiSchemas", api)
        attribute_spec(spec, "radius", Sdf.ValueTypeNames.Double, r)
        attribute_spec(
            spec, "extent", Sdf.ValueTypeNames.Float3Array, Vt.Vec3fArray([(-r, -r, -r), (r, r, r)])
        )
        attribute_spec(spec, "xformOp:translate", Sdf.ValueTypeNames.Double3, Gf.Vec3d(*centre.tolist()))
        _ops(spec, ["xformOp:translate"])
        return
    tail = collider.tail - head
    height = float(np.linalg.norm(tail - centre))
    spec = define_prim_spec(layer, path, "Capsule")
    spec.SetInfo("apiSchemas", api)
    attribute_spec(spec, "radius", Sdf.ValueTypeNames.Double, r)
    attribute_spec(spec, "height", Sdf.ValueTypeNames.Double, height)
    attribute_spec(spec, "axis", Sdf.ValueTypeNames.Token, "Z", uniform=True)
    h = height / 2 + r
    attribute_spec(spec, "extent", Sdf.ValueTypeNames.Float3Array, Vt.Vec3fArray([(-r, -r, -h), (r, r, h)]))
    _matrix_op(spec, _capsule_frame(centre, tail))


def _unique(names: list[str]) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for name in names:
        parts = [identifier(p) for p in name.split("/") if p] or ["Prim"]
        key = "/".join(parts)
        if key in seen:
            seen[key] += 1
            parts[-1] = f"{parts[-1]}_{seen[key]}"
            key = "/".join(parts)
        seen.setdefault(key, 0)
        out.append(key)
    return out


def groom_layer(groom: Groom) -> Sdf.Layer:
    """The groom as an anonymous layer (nothing touches the disk)."""
    layer = Sdf.Layer.CreateAnonymous("groom.usda")
    layer.documentation = groom.doc
    layer.defaultPrim = CHARACTER.lstrip("/")
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.upAxis, groom.up.upper())
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.metersPerUnit, float(groom.meters_per_unit))
    rotation = up_matrix(groom.source_up, groom.up)
    head_source = np.asarray(groom.head, dtype=np.float64)
    names = _unique([p.name for p in groom.prims])
    collider_names = _unique([c.name for c in groom.colliders])
    skeletons = []
    for prim, name in zip(groom.prims, names, strict=True):
        points = prim.strands.points if prim.transform is not None else prim.strands.points - head_source
        skeletons.append(
            Skeletons(
                path=f"{HAIR}/{name}",
                points=points,
                counts=prim.strands.counts,
                radius=prim.radius,
                weight=prim.weight,
                threshold=groom.threshold,
                spline=prim.spline,
            )
        )
    for sk in skeletons:
        sk.check()
    with Sdf.ChangeBlock():
        character = define_prim_spec(layer, CHARACTER, "Xform")
        character.kind = "component"
        head = define_prim_spec(layer, HEAD, "Xform")
        attribute_spec(
            head,
            "xformOp:translate",
            Sdf.ValueTypeNames.Double3,
            Gf.Vec3d(*(head_source @ rotation).tolist()),
        )
        attribute_spec(head, "xformOp:rotateXYZ", Sdf.ValueTypeNames.Float3, Gf.Vec3f(0.0, 0.0, 0.0))
        _ops(head, ["xformOp:translate", "xformOp:rotateXYZ"])
        hair = define_prim_spec(layer, HAIR, "Xform")
        if not np.allclose(rotation, np.eye(3)):
            _matrix_op(hair, _axes_matrix(rotation))
        for name in names:  # nested source paths get plain Xform parents
            parts = name.split("/")
            for depth in range(1, len(parts)):
                parent = f"{HAIR}/{'/'.join(parts[:depth])}"
                if not layer.GetPrimAtPath(parent):
                    define_prim_spec(layer, parent, "Xform")
        if groom.colliders:
            folder = define_prim_spec(layer, COLLIDERS, "Xform")
            if not np.allclose(rotation, np.eye(3)):
                _matrix_op(folder, _axes_matrix(rotation))
            for collider, name in zip(groom.colliders, collider_names, strict=True):
                _author_collider(layer, f"{COLLIDERS}/{name}", collider, head_source)
    write_skeletons(layer, skeletons, check=False)
    with Sdf.ChangeBlock():
        for prim, sk in zip(groom.prims, skeletons, strict=True):
            spec = layer.GetPrimAtPath(sk.path)
            if prim.transform is not None:
                m = np.array(prim.transform, dtype=np.float64)
                m[3, :3] -= head_source
                _matrix_op(spec, m)
            attrs = prim.strands.attributes
            if "color" in attrs:
                attribute_spec(
                    spec,
                    "primvars:displayColor",
                    Sdf.ValueTypeNames.Color3fArray,
                    vec3f_array(attrs["color"]),
                    interpolation="vertex",
                )
            if "opacity" in attrs:
                attribute_spec(
                    spec,
                    "primvars:displayOpacity",
                    Sdf.ValueTypeNames.FloatArray,
                    float_array(attrs["opacity"]),
                    interpolation="vertex",
                )
            if prim.spring_source is not None:
                for param in SPRING_PARAMETERS:
                    attribute_spec(
                        spec,
                        SPRING_PREFIX + param,
                        Sdf.ValueTypeNames.FloatArray,
                        float_array(attrs[param]),
                        custom=True,
                        interpolation="vertex",
                    )
                attribute_spec(
                    spec,
                    SPRING_PREFIX + "gravityDir",
                    Sdf.ValueTypeNames.Vector3fArray,
                    vec3f_array(attrs["gravityDir"]),
                    custom=True,
                    interpolation="vertex",
                )
                attribute_spec(
                    spec,
                    "celhair:spring:source",
                    Sdf.ValueTypeNames.String,
                    prim.spring_source,
                    uniform=True,
                    custom=True,
                )
                rel = Sdf.RelationshipSpec(spec, "celhair:spring:colliders", custom=True)
                rel.targetPathList.explicitItems = [
                    Sdf.Path(f"{COLLIDERS}/{collider_names[index]}") for index in prim.colliders
                ]
    return layer


def write_groom(groom: Groom, target: str | Path) -> Path:
    """Write the groom to ``target`` atomically (format from its extension)."""
    return export_layer(groom_layer(groom), target)
