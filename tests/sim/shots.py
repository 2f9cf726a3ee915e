"""Small in-memory shots for the simulator's tests: a few skeletons under a head Xform
whose translate/rotate follow a given path, sampled at a given frame rate."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

from celhair.examples import side_tail
from celhair.schemas.skeleton import Skeletons, write_skeletons
from celhair.usd_specs import define_prim_spec

HEAD = "/Character/Head"
TAIL = "/Character/Head/Hair/Tail"

_TYPES = {
    bool: Sdf.ValueTypeNames.Bool,
    int: Sdf.ValueTypeNames.Int,
    float: Sdf.ValueTypeNames.Double,
    str: Sdf.ValueTypeNames.Token,
}


def still(t: float):
    return (0.0, 0.0, 1.55), (0.0, 0.0, 0.0)


def sway(amplitude: float = 0.06, period: float = 1.0):
    def path(t: float):
        return (amplitude * np.sin(2 * np.pi * t / period), 0.0, 1.55), (0.0, 0.0, 0.0)

    return path


def tail_skeletons(count: int) -> Skeletons:
    """The first ``count`` skeletons of the side-tail example."""
    sk = side_tail.skeletons()
    n = 12 * count
    return Skeletons(TAIL, sk.points[:n], sk.counts[:count], sk.radius[:n], sk.weight[:n], sk.threshold)


def make_shot(
    skeletons: Skeletons,
    *,
    fps: float = 24.0,
    last_frame: int = 24,
    head: Callable[[float], tuple] = still,
    dynamics: dict | None = None,
    spheres: dict[str, float] | None = None,
    world_spheres: dict[str, tuple] | None = None,
    meters_per_unit: float = 1.0,
) -> Usd.Stage:
    """A shot with frames 0..last_frame at ``fps`` (time code f is f / fps seconds).

    ``dynamics`` maps CelHairDynamicsAPI names (without the prefix) to values;
    ``spheres`` maps head-relative sphere prim names to radii (colliders);
    ``world_spheres`` maps names to (centre, radius) of colliders under /Character.
    """
    layer = Sdf.Layer.CreateAnonymous("test-shot.usda")
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.upAxis, UsdGeom.Tokens.z)
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.metersPerUnit, meters_per_unit)
    layer.defaultPrim = "Character"
    layer.startTimeCode, layer.endTimeCode = 0, last_frame
    layer.timeCodesPerSecond = layer.framesPerSecond = fps
    with Sdf.ChangeBlock():
        define_prim_spec(layer, "/Character", "Xform")
        spec = define_prim_spec(layer, HEAD, "Xform")
        translate = Sdf.AttributeSpec(spec, "xformOp:translate", Sdf.ValueTypeNames.Double3)
        rotate = Sdf.AttributeSpec(spec, "xformOp:rotateXYZ", Sdf.ValueTypeNames.Float3)
        order = Sdf.AttributeSpec(spec, "xformOpOrder", Sdf.ValueTypeNames.TokenArray, Sdf.VariabilityUniform)
        order.default = Vt.TokenArray(["xformOp:translate", "xformOp:rotateXYZ"])
        for frame in range(last_frame + 1):
            tr, rot = head(frame / fps)
            layer.SetTimeSample(translate.path, float(frame), Gf.Vec3d(*[v / meters_per_unit for v in tr]))
            layer.SetTimeSample(rotate.path, float(frame), Gf.Vec3f(*rot))
        define_prim_spec(layer, f"{HEAD}/Hair", "Xform")
        colliders = [(f"{HEAD}/{name}", None, r) for name, r in (spheres or {}).items()]
        colliders += [(f"/Character/{name}", c, r) for name, (c, r) in (world_spheres or {}).items()]
        for path, centre, radius in colliders:
            sphere = define_prim_spec(layer, path, "Sphere")
            attr = Sdf.AttributeSpec(sphere, "radius", Sdf.ValueTypeNames.Double)
            attr.default = radius / meters_per_unit
            if centre is not None:
                op = Sdf.AttributeSpec(sphere, "xformOp:translate", Sdf.ValueTypeNames.Double3)
                op.default = Gf.Vec3d(*[v / meters_per_unit for v in centre])
                ops = Sdf.AttributeSpec(
                    sphere, "xformOpOrder", Sdf.ValueTypeNames.TokenArray, Sdf.VariabilityUniform
                )
                ops.default = Vt.TokenArray(["xformOp:translate"])
            api = Sdf.TokenListOp()
            api.prependedItems = ["PhysicsCollisionAPI"]
            sphere.SetInfo("apiSchemas", api)
    sk = Skeletons(
        skeletons.path,
        skeletons.points / meters_per_unit,
        skeletons.counts,
        skeletons.radius / meters_per_unit,
        skeletons.weight,
        skeletons.threshold,
    )
    write_skeletons(layer, [sk])
    spec = layer.GetPrimAtPath(sk.path)
    api = Sdf.TokenListOp()
    api.prependedItems = ["CelHairBlobbyAPI", "CelHairDynamicsAPI"]
    spec.SetInfo("apiSchemas", api)
    for name, value in (dynamics or {}).items():
        attr = Sdf.AttributeSpec(
            spec, f"celhair:dynamics:{name}", _TYPES[type(value)], Sdf.VariabilityUniform
        )
        attr.default = value
    return Usd.Stage.Open(layer)
