"""What a render sees of a stage at one time code: camera and resolution, light
directions, the head-local shading frame, the hair (every CelHairBlobbyAPI prim,
strongest layer's points, so a simulation layer's samples are used) grouped into
blobby fields, the meshes and other gprims as triangles, and the materials.

- Camera and resolution: ``--camera`` / ``--res`` if given, else the
  ``UsdRender.Settings`` prim named by the stage's ``renderSettingsPrimPath``
  (else the only RenderSettings prim), else the only Camera of the stage.
- Lights: each visible ``UsdLux.DistantLight``; the light shines along its -Z,
  so the direction towards it is its +Z axis in world space. With no light the
  camera is the light (a headlight).
- Head frame: the local-to-world axes of the hair's nearest ancestor Xform
  named ``Head`` (the examples' ``/Character/Head``), else the world axes with
  E_z along the stage's up axis. Shading (eqs. 18-26) happens in this frame.
- Hair: the checked world arrays of ``procedurals.field`` (``check_skeletons``,
  ``world_arrays``: the same door as cook and sim, so a curve the field cannot
  evaluate is one error line, not a frame). Prims with equal threshold and spline
  blend into one field (the paper's one threshold per hair model); others become
  separate fields composited by depth. Radii scale with the prim's transform
  (``celhair.xform.uniform_scale``). The renderer evaluates one primitive per
  skeleton in both modes (``--mode paper`` changes the closest-point method and
  the marching, not the field), so its two modes march the same surface.
- Meshes: ``UsdGeom.Mesh`` (polygons fanned into triangles), ``Sphere`` and
  ``Cube`` (tessellated), visible and of purpose default or render. Spheres and
  subdivision meshes shade with interpolated vertex normals, meshes with
  ``subdivisionScheme = "none"`` and cubes with flat facets.
- Ids: hair curves get ids 1.. in prim order, then each surface prim one id.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pxr import Usd, UsdGeom, UsdLux, UsdRender

from celhair import memory
from celhair.digest import content_digest
from celhair.errors import CelHairError
from celhair.procedurals.field import check_skeletons, world_arrays
from celhair.render.camera import PinholeCamera, read_camera
from celhair.render.toon import ToonMaterial, bound_toon_material, display_color
from celhair.schemas.skeleton import Skeletons, read_skeletons
from celhair.xform import head_frame

SPHERE_SEGMENTS = (96, 48)  # longitude x latitude steps of a tessellated Sphere


@dataclasses.dataclass
class HairField:
    """Skeletons of one or more prims that blend into one blobby field (world space)."""

    points: np.ndarray  # (N, 3) float32
    counts: np.ndarray  # (C,) int32
    radius: np.ndarray  # (N,) float32
    weight: np.ndarray  # (N,) float32
    threshold: float
    spline: str
    curve_material: np.ndarray  # (C,) int32
    id_base: int
    prims: list[str]


@dataclasses.dataclass
class SurfacePiece:
    """One gprim as world-space triangles; ``normals`` (V, 3) are smooth vertex
    normals (spheres, subdivision meshes), None for flat facets."""

    prim: str
    vertices: np.ndarray  # (V, 3) float32
    triangles: np.ndarray  # (T, 3) uint32
    material: np.ndarray  # (T,) int32
    ids: np.ndarray  # (T,) uint32
    normals: np.ndarray | None = None


@dataclasses.dataclass
class RenderScene:
    file: str
    time: float
    camera: PinholeCamera
    width: int
    height: int
    settings_path: str
    lights: np.ndarray  # (K, 3) unit vectors towards the lights
    head: np.ndarray  # (3, 3) rows E_x, E_y, E_z
    head_path: str
    materials: list[ToonMaterial]
    hair: list[HairField]
    surfaces: list[SurfacePiece]
    ids: list[tuple[int, int, str]]  # (first id, count, prim path)

    @property
    def hair_curve_count(self) -> int:
        return sum(int(h.counts.size) for h in self.hair)

    def min_iso_radius(self) -> float:
        """The thinnest isolated-skeleton iso radius r * x(w) over every node (world units)."""
        from celhair._core import procedurals as core

        best = math.inf
        for h in self.hair:
            per_node = h.radius * core.iso_fraction(
                np.ascontiguousarray(h.weight, dtype=np.float32), h.threshold
            )
            per_node = per_node[per_node > 0]
            if per_node.size:
                best = min(best, float(per_node.min()))
        return best


def _settings_prim(stage: Usd.Stage) -> Usd.Prim | None:
    path = (
        stage.GetMetadata("renderSettingsPrimPath")
        if stage.HasAuthoredMetadata("renderSettingsPrimPath")
        else ""
    )
    if path:
        prim = stage.GetPrimAtPath(path)
        if prim and prim.IsA(UsdRender.Settings):
            return prim
    found = [p for p in stage.Traverse() if p.IsA(UsdRender.Settings)]
    return found[0] if len(found) == 1 else None


def _camera_prim(stage: Usd.Stage, camera_path: str | None, settings: Usd.Prim | None, file: str) -> Usd.Prim:
    if camera_path:
        prim = stage.GetPrimAtPath(camera_path) if camera_path.startswith("/") else None
        if not prim:
            cameras = [str(p.GetPath()) for p in stage.Traverse() if p.IsA(UsdGeom.Camera)]
            raise CelHairError(
                f"no prim at --camera {camera_path}",
                file=file,
                fix=f"pass one of: {', '.join(cameras) or 'no cameras in this stage'}",
            )
        return prim
    if settings is not None:
        targets = UsdRender.Settings(settings).GetCameraRel().GetForwardedTargets()
        if targets:
            prim = stage.GetPrimAtPath(targets[0])
            if not prim:
                raise CelHairError(
                    f"render settings camera {targets[0]} does not exist",
                    file=file,
                    prim=str(settings.GetPath()),
                    fix="fix the camera relationship or pass --camera",
                )
            return prim
    cameras = [p for p in stage.Traverse() if p.IsA(UsdGeom.Camera)]
    if len(cameras) == 1:
        return cameras[0]
    if not cameras:
        raise CelHairError(
            "the stage has no camera and no render settings camera",
            file=file,
            fix="add a UsdGeom.Camera (and UsdRender.Settings) or pass --camera PATH",
        )
    raise CelHairError(
        f"the stage has {len(cameras)} cameras and no render settings camera",
        file=file,
        fix=f"pass --camera with one of: {', '.join(str(c.GetPath()) for c in cameras)}",
    )


def _visible(prim: Usd.Prim, time: Usd.TimeCode) -> bool:
    imageable = UsdGeom.Imageable(prim)
    if not imageable:
        return True
    if imageable.ComputeVisibility(time) == UsdGeom.Tokens.invisible:
        return False
    return imageable.ComputePurpose() in (UsdGeom.Tokens.default_, UsdGeom.Tokens.render)


def _lights(stage: Usd.Stage, time: Usd.TimeCode, camera: PinholeCamera) -> np.ndarray:
    cache = UsdGeom.XformCache(time)
    directions = []
    for prim in stage.Traverse():
        if not prim.IsA(UsdLux.DistantLight) or not _visible(prim, time):
            continue
        light = UsdLux.DistantLight(prim)
        if (light.GetIntensityAttr().Get(time) or 0.0) <= 0.0:
            continue
        z = np.array(cache.GetLocalToWorldTransform(prim), dtype=np.float64)[2, :3]
        if np.linalg.norm(z) > 0:
            directions.append(z / np.linalg.norm(z))
    if not directions:
        directions.append(camera.back.copy())  # a headlight
    return np.array(directions, dtype=np.float32)


def _sphere(radius: float) -> tuple[np.ndarray, np.ndarray]:
    nu, nv = SPHERE_SEGMENTS
    theta = np.linspace(0.0, np.pi, nv + 1)
    phi = np.linspace(0.0, 2.0 * np.pi, nu, endpoint=False)
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    verts = np.stack([st * np.cos(phi), st * np.sin(phi), np.broadcast_to(ct, (nv + 1, nu))], axis=-1)
    verts = (radius * verts).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nv), np.arange(nu), indexing="ij")
    a = i * nu + j
    b = i * nu + (j + 1) % nu
    c = a + nu
    d = b + nu
    tris = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3), np.stack([b, c, d], -1).reshape(-1, 3)])
    return verts, tris


def _cube(size: float) -> tuple[np.ndarray, np.ndarray]:
    h = 0.5 * size
    verts = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)], dtype=np.float64)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = [(q[0], q[1], q[2]) for q in quads] + [(q[0], q[2], q[3]) for q in quads]
    return verts, np.array(tris)


def _mesh_triangles(mesh: UsdGeom.Mesh, time: Usd.TimeCode, file: str) -> tuple[np.ndarray, np.ndarray]:
    points = mesh.GetPointsAttr().Get(time)
    counts = mesh.GetFaceVertexCountsAttr().Get(time)
    indices = mesh.GetFaceVertexIndicesAttr().Get(time)
    if points is None or counts is None or indices is None:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    points = np.asarray(points, dtype=np.float64)
    counts = np.asarray(counts, dtype=np.int64)
    indices = np.asarray(indices, dtype=np.int64)
    if counts.sum() != indices.size or (indices.size and (indices.min() < 0 or indices.max() >= len(points))):
        raise CelHairError(
            "faceVertexCounts/faceVertexIndices do not match the points",
            file=file,
            prim=str(mesh.GetPath()),
            fix="fix the mesh topology",
        )
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    tris = []
    for k in range(3, int(counts.max(initial=0)) + 1):  # fan each polygon of k >= 3 corners
        faces = starts[counts == k]
        for j in range(1, k - 1):
            tris.append(np.stack([indices[faces], indices[faces + j], indices[faces + j + 1]], axis=1))
    tris = np.concatenate(tris) if tris else np.zeros((0, 3), dtype=np.int64)
    return points, tris


def _transform(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    return points @ matrix[:3, :3] + matrix[3, :3]


def _vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals of a triangle mesh (world space)."""
    v = vertices[triangles]
    face = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, triangles[:, k], face)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.where(length > 0, normals / np.maximum(length, 1e-30), 0.0)


def _surface_geometry(
    prim: Usd.Prim, tc: Usd.TimeCode, matrix: np.ndarray, file: str, cache: dict | None, used: set
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None] | None:
    """A Mesh, Sphere or Cube as world-space (vertices float32, triangles uint32, smooth
    normals or None); None when it has no triangles. With ``cache``, kept by a digest of
    what it is made from (its authored values and transform), so reading a stage again
    after a hair edit does not tessellate and re-normal its meshes."""
    if prim.IsA(UsdGeom.Mesh):
        mesh = UsdGeom.Mesh(prim)
        inputs = [mesh.GetPointsAttr().Get(tc), mesh.GetFaceVertexCountsAttr().Get(tc)]
        inputs += [mesh.GetFaceVertexIndicesAttr().Get(tc), mesh.GetSubdivisionSchemeAttr().Get()]
        inputs = [np.asarray(v) if v is not None and not isinstance(v, str) else v for v in inputs]
    elif prim.IsA(UsdGeom.Sphere):
        inputs = ["sphere", UsdGeom.Sphere(prim).GetRadiusAttr().Get(tc)]
    else:
        inputs = ["cube", UsdGeom.Cube(prim).GetSizeAttr().Get(tc)]
    key = (str(prim.GetPath()), content_digest([*inputs, matrix]))
    used.add(key)
    if cache is not None and key in cache:
        return cache[key]
    smooth = False
    if prim.IsA(UsdGeom.Mesh):
        v, t = _mesh_triangles(UsdGeom.Mesh(prim), tc, file)
        smooth = inputs[3] != UsdGeom.Tokens.none
    elif prim.IsA(UsdGeom.Sphere):
        v, t = _sphere(float(inputs[1]))
        smooth = True
    else:
        v, t = _cube(float(inputs[1]))
    geometry = None
    if len(t):
        world = _transform(np.asarray(v, dtype=np.float64), matrix)
        t = np.asarray(t, dtype=np.int64)
        geometry = (
            np.ascontiguousarray(world, dtype=np.float32),
            np.ascontiguousarray(t, dtype=np.uint32),
            np.ascontiguousarray(_vertex_normals(world, t), dtype=np.float32) if smooth else None,
        )
    if cache is not None:
        cache[key] = geometry
    return geometry


MAX_SIDE = 32768  # pixels per side (--help states it)
BYTES_PER_PIXEL = 128  # the frame's float buffers (68 B), outlines and the EXR's conversion


def check_resolution(width: int, height: int, what: str, *, file=None, prim=None) -> None:
    """Refuse, before any allocation, a size past MAX_SIDE or one whose frame
    buffers cannot fit in the memory a command may take (celhair.memory)."""
    if width > MAX_SIDE or height > MAX_SIDE:
        raise CelHairError(
            f"{what} {width}x{height} is past the {MAX_SIDE} pixels-per-side cap",
            file=file,
            prim=prim,
            fix=f"render at most {MAX_SIDE}x{MAX_SIDE}",
        )
    memory.require(
        width * height * BYTES_PER_PIXEL,
        f"{what} {width}x{height} (its frame buffers)",
        file=file,
        prim=prim,
        fix="render a smaller resolution",
    )


def read_scene(
    stage: Usd.Stage,
    time: float,
    *,
    file: str,
    camera_path: str | None = None,
    resolution: tuple[int, int] | None = None,
    surface_cache: dict | None = None,
) -> RenderScene:
    """Everything a render of ``stage`` at time code ``time`` needs (see the module doc).
    ``surface_cache``: a dict kept between reads of one stage (the editor's), holding
    each surface's world geometry by its content (entries no longer read are dropped)."""
    tc = Usd.TimeCode(time)
    settings = _settings_prim(stage)
    width, height, pixel_aspect = 960, 540, 1.0
    if settings is not None:
        s = UsdRender.Settings(settings)
        res = s.GetResolutionAttr().Get()
        if res is not None:
            width, height = int(res[0]), int(res[1])
        pixel_aspect = float(s.GetPixelAspectRatioAttr().Get() or 1.0)
    if resolution is not None:
        width, height = resolution
    if width <= 0 or height <= 0:
        raise CelHairError(
            f"resolution {width}x{height} is not positive",
            file=file,
            prim=str(settings.GetPath()) if settings else None,
            fix="author or pass --res WxH",
        )
    check_resolution(
        width,
        height,
        "--res" if resolution is not None else "resolution",
        file=file,
        prim=None if resolution is not None or settings is None else str(settings.GetPath()),
    )
    if not (math.isfinite(pixel_aspect) and pixel_aspect > 0):
        raise CelHairError(
            f"pixelAspectRatio {pixel_aspect} is not a positive number",
            file=file,
            prim=str(settings.GetPath()) if settings else None,
            fix="author a pixelAspectRatio above 0",
        )
    camera = read_camera(
        _camera_prim(stage, camera_path, settings, file),
        tc,
        width,
        height,
        pixel_aspect=pixel_aspect,
        file=file,
    )

    materials: list[ToonMaterial] = []
    index: dict[object, int] = {}

    def material_index(material: ToonMaterial, key) -> int:
        if key not in index:
            index[key] = len(materials)
            materials.append(material)
        return index[key]

    skeletons: list[Skeletons] = [
        sk
        for sk in read_skeletons(stage, tc)
        if _visible(
            stage.GetPrimAtPath(sk.path), tc
        )  # an empty prim is refused by the check, as in cook and sim
    ]
    for sk in skeletons:
        check_skeletons(sk, file)
    groups: dict[tuple[float, str], list[tuple[Skeletons, int]]] = {}
    for sk in skeletons:
        bound = bound_toon_material(stage.GetPrimAtPath(sk.path), file)
        m = material_index(bound or ToonMaterial(path=""), bound.path if bound else "default-hair")
        groups.setdefault((sk.threshold, sk.spline), []).append((sk, m))

    hair: list[HairField] = []
    ids: list[tuple[int, int, str]] = []
    next_id = 1
    for (threshold, spline), members in groups.items():
        first = next_id
        for sk, _ in members:
            ids.append((next_id, sk.curve_count, sk.path))
            next_id += sk.curve_count
        arrays = world_arrays([sk for sk, _ in members])
        curve_material = [np.full(sk.curve_count, m) for sk, m in members]
        hair.append(
            HairField(
                points=arrays["points"],
                counts=arrays["counts"],
                radius=arrays["radius"],
                weight=arrays["weight"],
                threshold=float(threshold),
                spline=spline,
                curve_material=np.concatenate(curve_material).astype(np.int32),
                id_base=first,
                prims=[sk.path for sk, _ in members],
            )
        )

    cache = UsdGeom.XformCache(tc)
    surfaces: list[SurfacePiece] = []
    used: set = set()
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh) and not prim.IsA(UsdGeom.Sphere) and not prim.IsA(UsdGeom.Cube):
            continue
        if not _visible(prim, tc):
            continue
        matrix = np.array(cache.GetLocalToWorldTransform(prim), dtype=np.float64)
        geometry = _surface_geometry(prim, tc, matrix, file, surface_cache, used)
        if geometry is None:
            continue
        world, t, normals = geometry
        bound = bound_toon_material(prim, file)
        if bound is not None:
            m = material_index(bound, bound.path)
        else:
            m = material_index(
                ToonMaterial.from_display_color(display_color(prim, tc), str(prim.GetPath())),
                str(prim.GetPath()),
            )
        surfaces.append(
            SurfacePiece(
                prim=str(prim.GetPath()),
                vertices=world,
                triangles=t,
                material=np.full(len(t), m, dtype=np.int32),
                ids=np.full(len(t), next_id, dtype=np.uint32),
                normals=normals,
            )
        )
        ids.append((next_id, 1, str(prim.GetPath())))
        next_id += 1
    if surface_cache is not None:
        for key in set(surface_cache) - used:  # prims gone or changed
            del surface_cache[key]
    if not materials:
        materials.append(ToonMaterial())
    head, head_path = head_frame(stage, [sk.path for sk in skeletons], tc)
    return RenderScene(
        file=file,
        time=float(time),
        camera=camera,
        width=width,
        height=height,
        settings_path=str(settings.GetPath()) if settings else "",
        lights=_lights(stage, tc, camera),
        head=head,
        head_path=head_path,
        materials=materials,
        hair=hair,
        surfaces=surfaces,
        ids=ids,
    )
