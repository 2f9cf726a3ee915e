"""Small stages built for the render tests: straight skeletons seen side-on by a
camera on -Y looking along +Y, a distant light, render settings; and hair layers
of skeleton arrays for the tests that march or bound one directly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdRender, UsdShade

from celhair.render.toon import ToonMaterial, author_binding, author_toon_material
from celhair.schemas.skeleton import Skeletons, write_skeletons
from celhair.usd_specs import define_prim_spec

CAMERA_DISTANCE = 1.0
HALF_HEIGHT = 0.04  # image-plane half extent at distance 1 (vertical aperture / focal / 2)


def straight(z: float, radius: float, weight: float, nodes: int = 7, half_length: float = 0.3) -> dict:
    x = np.linspace(-half_length, half_length, nodes)
    points = np.stack([x, np.zeros(nodes), np.full(nodes, z)], axis=1)
    return dict(points=points, radius=np.full(nodes, radius), weight=np.full(nodes, weight))


def write_stage(
    path: Path,
    curves: list[dict],
    threshold: float,
    *,
    resolution=(64, 64),
    camera: bool = True,
    settings: bool = True,
    material: ToonMaterial | None = None,
    spline: str = "naturalCubic",
) -> Path:
    """A Z-up stage in metres with one skeleton prim /World/Hair holding ``curves``."""
    layer = Sdf.Layer.CreateAnonymous("render-test.usda")
    layer.defaultPrim = "World"
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.upAxis, UsdGeom.Tokens.z)
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.metersPerUnit, 1.0)
    sk = Skeletons(
        path="/World/Hair",
        points=np.concatenate([c["points"] for c in curves]),
        counts=[len(c["points"]) for c in curves],
        radius=np.concatenate([c["radius"] for c in curves]),
        weight=np.concatenate([c["weight"] for c in curves]),
        threshold=threshold,
        spline=spline,
    )
    write_skeletons(layer, [sk])
    layer.GetPrimAtPath("/World").typeName = "Xform"
    if material is not None:
        define_prim_spec(layer, "/World/Looks", "Scope")
        author_toon_material(layer, "/World/Looks/Toon", material)
        author_binding(layer, "/World/Hair", "/World/Looks/Toon")
    stage = Usd.Stage.Open(layer)
    if camera:
        cam = UsdGeom.Camera.Define(stage, "/World/Camera")
        cam.CreateFocalLengthAttr(50.0)
        cam.CreateVerticalApertureAttr(2 * HALF_HEIGHT * 50.0)
        cam.CreateHorizontalApertureAttr(2 * HALF_HEIGHT * 50.0 * resolution[0] / resolution[1])
        cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 10.0))
        xf = UsdGeom.Xformable(cam)
        xf.AddTranslateOp().Set(Gf.Vec3d(0.0, -CAMERA_DISTANCE, 0.0))
        xf.AddRotateXYZOp().Set(Gf.Vec3f(90.0, 0.0, 0.0))  # look along +Y, Z up
    light = UsdLux.DistantLight.Define(stage, "/World/Key")
    UsdGeom.Xformable(light).AddRotateXYZOp().Set(Gf.Vec3f(60.0, 0.0, 20.0))
    if settings:
        rs = UsdRender.Settings.Define(stage, "/Render/Settings")
        rs.CreateResolutionAttr(Gf.Vec2i(*resolution))
        if camera:
            rs.CreateCameraRel().SetTargets([Sdf.Path("/World/Camera")])
        stage.SetMetadata("renderSettingsPrimPath", "/Render/Settings")
    layer.Export(str(path))
    return path


def pixel_half_width(radius: float, height: int) -> float:
    """Half the pixel height of a tube of ``radius`` at the camera distance, seen side-on."""
    d = CAMERA_DISTANCE
    return radius / np.sqrt(d * d - radius * radius) / HALF_HEIGHT * height / 2.0


def bind(stage_path: Path, prim: str, material: str) -> None:
    stage = Usd.Stage.Open(str(stage_path))
    UsdShade.MaterialBindingAPI.Apply(stage.GetPrimAtPath(prim)).Bind(UsdShade.Material.Get(stage, material))
    stage.Save()


def hanging_curve(folder: Path, nodes: int, spacing: float = 0.002, radius: float = 0.002) -> Path:
    """One skeleton of ``nodes`` nodes hanging straight down with a wobble of half its
    radius, so its bounding box, and a mesh lattice over it, grow with its length alone
    (the scaling benchmark's and tests' curve); rendered at 64x36."""
    t = np.arange(nodes) * spacing
    wobble = 0.5 * radius * np.sin(t / 0.05)
    points = np.stack([wobble, np.zeros(nodes), -t], axis=1)
    curve = dict(points=points, radius=np.full(nodes, radius), weight=np.ones(nodes))
    return write_stage(folder / f"curve{nodes}.usda", [curve], 0.5, resolution=(64, 36))


def groom_arrays(sk: Skeletons) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A groom's points, counts, radius and weight as the C++ kernels take them."""
    return (
        sk.points.astype(np.float32),
        sk.counts.astype(np.int32),
        sk.radius.astype(np.float32),
        sk.weight.astype(np.float32),
    )


def hair_layer(points, counts, radius, weight, threshold: float, primitive: str = "curve"):
    """A render HairLayer of skeleton arrays: natural cubic splines, exact distance,
    material 0, ids from 1."""
    from celhair._core import render as core

    material = np.zeros(len(counts), np.int32)
    return core.HairLayer(
        points, counts, radius, weight, threshold, "naturalCubic", "exact", primitive, material, 1
    )


def groom_layer_and_field(sk: Skeletons, primitive: str = "curve"):
    """A groom's arrays (groom_arrays), its HairLayer (hair_layer) and the matching
    procedurals BlobbyField: the marcher's answers and the field to check them against."""
    from celhair._core import procedurals as pcore

    arrays = groom_arrays(sk)
    layer = hair_layer(*arrays, sk.threshold, primitive)
    field = pcore.BlobbyField(*arrays, sk.threshold, "naturalCubic", "exact", primitive)
    return arrays, layer, field
