"""Cooking the blobby field into geometry for tools that cannot evaluate it.

``mesh``
    Per frame and skeleton prim, f is sampled on a lattice of ``voxel`` spacing
    over the prim's span boxes (C++ ``sample_grid``: lattice points outside every
    box read -threshold exactly, blocks that provably hold no surface carry a
    sign-correct value, every other point is exact), polygonised at f = 0 by
    scikit-image's Lewiner marching cubes, and given normals from the analytic
    gradient (-grad f / |grad f|, outwards). One ``UsdGeom.Mesh`` per prim.
``curves``
    Preview ``BasisCurves`` (cubic Catmull-Rom, pinned) through ``samples`` points
    per span of the field's own spline, widths = 2 r(t) x_iso(w(t)), the diameter
    of an isolated skeleton's surface (f_density(x_iso) w = threshold).

Both write a ``UsdProc.GenerativeProcedural`` prim ``<Skeleton>Cooked`` beside
each skeleton prim (``proceduralSystem = "celhair"``, relationship
``celhair:sources`` to the skeleton, the cook settings as constant primvars)
with the geometry as its child, in the skeleton's parent space, into a new layer
that sublayers the source stage. Every frame is sampled (``points``, topology,
``normals``, ``extent``), and the layer is written atomically.

For toon shaders in other tools, cooked meshes also carry, per vertex and frame,
the normal's latitude and longitude in the head frame (the frame the renderer
shades in, eqs. 19-23; see render/scene.py):

- ``primvars:celhair:latitude`` = N . E_z (V_latitude, eq. 19), in [-1, 1];
- ``primvars:celhair:longitude`` = atan2(N . E_y, N . E_x), radians in (-pi, pi]:
  the horizontal direction whose cosine with the light's is eq. 23;
- ``primvars:latlong`` (texCoord2f, a UV set): u = longitude / 2 pi + 1/2,
  v = I_latitude = (latitude + 1) / 2 (eq. 22). The angel ring (eq. 18 with one
  light) depends on v alone: a band of v around the light's latitude;
- ``primvars:displayColor``: the skeleton's displayColor, else the preview
  colour of its bound CelHairToon material.

Minimal USD written for one prim (mesh)::

    over "Hair" {
        def GenerativeProcedural "WispCooked" {
            token proceduralSystem = "celhair"
            rel celhair:sources = </Character/Head/Hair/Wisp>
            token primvars:celhair:cook:to = "mesh" (interpolation = "constant")
            float primvars:celhair:cook:voxel = 0.001 (interpolation = "constant")
            def Mesh "Mesh" {
                uniform token subdivisionScheme = "none"
                point3f[] points.timeSamples = {1: [...]}
                normal3f[] normals.timeSamples = {1: [...]} (interpolation = "vertex")
                float[] primvars:celhair:latitude.timeSamples = {1: [...]} (interpolation = "vertex")
                float[] primvars:celhair:longitude.timeSamples = {1: [...]} (interpolation = "vertex")
                texCoord2f[] primvars:latlong.timeSamples = {1: [...]} (interpolation = "vertex")
                color3f[] primvars:displayColor = [(0.26, 0.07, 0.03)] (interpolation = "constant")
                int[] faceVertexCounts.timeSamples = {1: [3, 3, ...]}
                int[] faceVertexIndices.timeSamples = {1: [...]}
            }
        }
    }
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, Vt

from celhair import memory
from celhair._core import procedurals as core
from celhair.errors import CelHairError
from celhair.fileio import export_layer, open_stage
from celhair.frames import stage_frames
from celhair.procedurals.field import Field, check_skeletons, world_arrays
from celhair.schemas.skeleton import Skeletons, read_prim, skeleton_prims
from celhair.usd_specs import attribute_spec, define_prim_spec, overlay_layer, sublayer_path
from celhair.xform import head_frame

TARGETS = ("mesh", "curves")
DEFAULT_VOXEL = 0.001
MAX_LATTICE_POINTS = 200_000_000
# The sampled lattice (float32) and the block states beside it; marching cubes reads it in place.
LATTICE_BYTES_PER_POINT = 8
PROCEDURAL_SYSTEM = "celhair"
SOURCES_REL = "celhair:sources"


@dataclasses.dataclass
class MeshFrame:
    points: np.ndarray  # (V, 3) float32, parent space
    normals: np.ndarray  # (V, 3) float32
    faces: np.ndarray  # (F, 3) int32


def head_latlong(normals: np.ndarray, to_head: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Latitude N.E_z and longitude atan2(N.E_y, N.E_x) (radians) of parent-space
    normals (V, 3); ``to_head`` (3, 3) takes a parent-space row vector to head-frame
    components (parent rotation @ head frame rows transposed)."""
    n = np.asarray(normals, dtype=np.float64) @ to_head
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    return np.clip(n[:, 2], -1.0, 1.0), np.arctan2(n[:, 1], n[:, 0])


def latlong_uv(latitude: np.ndarray, longitude: np.ndarray) -> np.ndarray:
    """The ``latlong`` UV set (V, 2): u = longitude / 2 pi + 1/2, v = (latitude + 1) / 2."""
    return np.stack([longitude / (2.0 * np.pi) + 0.5, 0.5 * (latitude + 1.0)], axis=1)


def _preview_color(prim: Usd.Prim, time: Usd.TimeCode):
    """The colour tools without celhair show for a skeleton prim: its displayColor,
    else the diffuseColor of its bound material's UsdPreviewSurface, else None."""
    primvar = UsdGeom.PrimvarsAPI(prim).GetPrimvar("displayColor")
    if primvar and primvar.HasAuthoredValue():
        values = np.asarray(primvar.ComputeFlattened(time), dtype=np.float64).reshape(-1, 3)
        return tuple(float(v) for v in values.mean(axis=0)) if len(values) else None
    material, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    source = material.ComputeSurfaceSource()[0] if material else None
    if not source or source.GetShaderId() != "UsdPreviewSurface":
        return None
    diffuse = source.GetInput("diffuseColor")
    value = diffuse.Get(time) if diffuse else None
    return tuple(float(v) for v in value) if value is not None else None


def _to_head(stage: Usd.Stage, prim: Usd.Prim, time: Usd.TimeCode) -> np.ndarray:
    """(3, 3): parent-space row vectors of ``prim`` to head-frame components."""
    frame, _ = head_frame(stage, [str(prim.GetPath())], time)
    parent = np.array(UsdGeom.XformCache(time).GetParentToWorldTransform(prim), dtype=np.float64)[:3, :3]
    return parent @ np.asarray(frame, dtype=np.float64).T


@dataclasses.dataclass
class CurvesFrame:
    points: np.ndarray  # (P, 3)
    counts: np.ndarray  # (C,)
    widths: np.ndarray  # (P,)


def _in_parent_space(sk: Skeletons, prim: Usd.Prim, time: Usd.TimeCode) -> Skeletons:
    """The skeletons with the prim's own transform only (its parent's space), so the
    cooked prim, a sibling, follows the same parent animation."""
    local = np.array(UsdGeom.Xformable(prim).GetLocalTransformation(time), dtype=np.float64)
    return dataclasses.replace(sk, local_to_world=local)


def cook_mesh_frame(field: Field, voxel: float, threads: int = 0) -> MeshFrame:
    """Polygonise f = 0 of one field on a lattice of spacing ``voxel``."""
    from skimage.measure import marching_cubes

    lo, hi = field.bounds()
    origin = lo - voxel
    shape = tuple(int(np.ceil((hi[k] - lo[k]) / voxel)) + 3 for k in range(3))
    count = int(np.prod(shape, dtype=np.int64))
    if count > MAX_LATTICE_POINTS:
        raise CelHairError(
            f"--voxel {voxel:g} needs a lattice of {count:,} points (more than {MAX_LATTICE_POINTS:,})",
            prim=field.skeletons[0].path,
            fix="give a larger --voxel",
        )
    memory.require(
        count * LATTICE_BYTES_PER_POINT,
        f"--voxel {voxel:g} (a lattice of {count:,} points)",
        prim=field.skeletons[0].path,
        fix="give a larger --voxel",
    )
    volume, _ = field.core.sample_grid(tuple(float(v) for v in origin), float(voxel), shape, 3, threads)
    if volume.max() <= 0.0:
        empty = np.zeros((0, 3), np.float32)
        return MeshFrame(empty, empty, np.zeros((0, 3), np.int32))
    verts, faces, mc_normals, _ = marching_cubes(volume, 0.0, spacing=(voxel, voxel, voxel))
    points = (verts + origin).astype(np.float32)
    _, grad = field.value_grad(points)
    length = np.linalg.norm(grad, axis=1, keepdims=True)
    normals = np.where(length > 0, -grad / np.where(length > 0, length, 1.0), mc_normals).astype(np.float32)
    # Wind faces counter-clockwise seen from outside (USD rightHanded).
    tri = points[faces].astype(np.float64)
    winding = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    outward = normals[faces].sum(axis=1)
    if np.einsum("ij,ij->i", winding, outward).sum() < 0:
        faces = faces[:, [0, 2, 1]]
    return MeshFrame(points, normals, faces.astype(np.int32))


def cook_curves_frame(field: Field, samples: int = 4) -> CurvesFrame:
    """Dense preview curves of the field's splines: ``samples`` points per span plus each curve's end."""
    return _spline_curves(
        field.core.span_coefficients, field.core.span_curves, field.core.curve_count, field.threshold, samples
    )


def skeleton_curves(sk: Skeletons, samples: int = 4) -> CurvesFrame:
    """``cook_curves_frame`` of one skeleton prim in world space, from its spans alone
    (no field is built: the editor's overlay redraws them at every edit). Raises
    ValueError on data the splines cannot take (non-finite values)."""
    arrays = world_arrays([sk])
    coef, span_curve = core.spline_spans(
        arrays["points"], arrays["counts"], arrays["radius"], arrays["weight"], sk.spline
    )
    return _spline_curves(coef, span_curve, sk.curve_count, sk.threshold, samples)


def _spline_curves(coef, span_curve, curve_count: int, threshold: float, samples: int) -> CurvesFrame:
    """``samples`` points per span (coefficients (M, 5, 4)) plus each curve's end."""
    span_curve = np.asarray(span_curve).astype(np.int64)
    t = np.arange(samples) / samples
    last = np.r_[span_curve[1:] != span_curve[:-1], True]  # last span of each curve
    # Every span's samples, then the end point (t = 1) of each curve's last span.
    per_span = _evaluate(coef[:, :, None, :], t[None, None, :])  # (M, 5, S)
    ends = _evaluate(coef[last][:, :, None, :], np.ones((1, 1, 1)))  # (C, 5, 1)
    order = np.concatenate([np.repeat(np.arange(len(coef)), samples) * 2, np.flatnonzero(last) * 2 + 1])
    values = np.concatenate([per_span.transpose(0, 2, 1).reshape(-1, 5), ends[:, :, 0]])
    values = values[np.argsort(order, kind="stable")]
    counts = np.bincount(span_curve, minlength=curve_count) * samples + 1
    iso = core.iso_fraction(np.ascontiguousarray(values[:, 4]), threshold)
    widths = 2.0 * np.maximum(values[:, 3], 0.0) * iso
    return CurvesFrame(values[:, :3].astype(np.float32), counts.astype(np.int32), widths.astype(np.float32))


def _evaluate(coef: np.ndarray, t: np.ndarray) -> np.ndarray:
    return ((coef[..., 0] * t + coef[..., 1]) * t + coef[..., 2]) * t + coef[..., 3]


# ---- authoring ------------------------------------------------------------------


def _set(
    layer: Sdf.Layer, spec: Sdf.PrimSpec, name: str, type_name, value, time, *, uniform=False, interp=None
):
    """Author ``value`` as the default (``time`` None or a uniform attribute) or a time sample."""
    attr = attribute_spec(spec, name, type_name, uniform=uniform, interpolation=interp)
    if time is None or uniform:
        attr.default = value
    else:
        layer.SetTimeSample(attr.path, float(time), value)


def _extent(points: np.ndarray, pad: np.ndarray | float = 0.0) -> Vt.Vec3fArray:
    if len(points) == 0:
        return Vt.Vec3fArray([Gf.Vec3f(0, 0, 0), Gf.Vec3f(0, 0, 0)])
    pad = np.asarray(pad, dtype=np.float64).reshape(-1, 1) if np.ndim(pad) else pad
    lo = (points - pad).min(axis=0)
    hi = (points + pad).max(axis=0)
    return Vt.Vec3fArray.FromNumpy(np.stack([lo, hi]).astype(np.float32))


def _procedural_spec(layer: Sdf.Layer, skeleton_path: str, to: str, voxel: float, mode: str) -> Sdf.PrimSpec:
    src = Sdf.Path(skeleton_path)
    path = src.GetParentPath().AppendChild(f"{src.name}Cooked")
    spec = define_prim_spec(layer, path, "GenerativeProcedural")
    _set(layer, spec, "proceduralSystem", Sdf.ValueTypeNames.Token, PROCEDURAL_SYSTEM, None)
    rel = Sdf.RelationshipSpec(spec, SOURCES_REL, custom=True)
    rel.targetPathList.explicitItems = [src]
    const = "constant"
    _set(layer, spec, "primvars:celhair:cook:to", Sdf.ValueTypeNames.Token, to, None, interp=const)
    _set(layer, spec, "primvars:celhair:cook:mode", Sdf.ValueTypeNames.Token, mode, None, interp=const)
    if to == "mesh":
        _set(
            layer,
            spec,
            "primvars:celhair:cook:voxel",
            Sdf.ValueTypeNames.Float,
            float(voxel),
            None,
            interp=const,
        )
    return spec


def _author_mesh(
    layer: Sdf.Layer, parent: Sdf.PrimSpec, frame: MeshFrame, time, to_head: np.ndarray, colour
) -> None:
    spec = layer.GetPrimAtPath(parent.path.AppendChild("Mesh")) or define_prim_spec(
        layer, parent.path.AppendChild("Mesh"), "Mesh"
    )
    names = Sdf.ValueTypeNames
    latitude, longitude = head_latlong(frame.normals, to_head)
    for name, type_name, value in (
        ("primvars:celhair:latitude", names.FloatArray, Vt.FloatArray.FromNumpy(latitude.astype(np.float32))),
        (
            "primvars:celhair:longitude",
            names.FloatArray,
            Vt.FloatArray.FromNumpy(longitude.astype(np.float32)),
        ),
        (
            "primvars:latlong",
            names.TexCoord2fArray,
            Vt.Vec2fArray.FromNumpy(latlong_uv(latitude, longitude).astype(np.float32)),
        ),
    ):
        _set(layer, spec, name, type_name, value, time, interp="vertex")
    if colour is not None:
        _set(
            layer,
            spec,
            "primvars:displayColor",
            names.Color3fArray,
            Vt.Vec3fArray([Gf.Vec3f(*colour)]),
            None,
            interp="constant",
        )
    _set(layer, spec, "subdivisionScheme", names.Token, "none", None, uniform=True)
    _set(layer, spec, "orientation", names.Token, "rightHanded", None, uniform=True)
    _set(layer, spec, "doubleSided", names.Bool, False, None, uniform=True)
    _set(layer, spec, "points", names.Point3fArray, Vt.Vec3fArray.FromNumpy(frame.points), time)
    _set(
        layer,
        spec,
        "normals",
        names.Normal3fArray,
        Vt.Vec3fArray.FromNumpy(frame.normals),
        time,
        interp="vertex",
    )
    counts = np.full(len(frame.faces), 3, np.int32)
    _set(layer, spec, "faceVertexCounts", names.IntArray, Vt.IntArray.FromNumpy(counts), time)
    _set(
        layer, spec, "faceVertexIndices", names.IntArray, Vt.IntArray.FromNumpy(frame.faces.reshape(-1)), time
    )
    extent = _extent(frame.points)
    _set(layer, spec, "extent", names.Float3Array, extent, time)
    _set(layer, parent, "extent", names.Float3Array, extent, time)


def _author_curves(layer: Sdf.Layer, parent: Sdf.PrimSpec, frame: CurvesFrame, time) -> None:
    spec = layer.GetPrimAtPath(parent.path.AppendChild("Curves")) or define_prim_spec(
        layer, parent.path.AppendChild("Curves"), "BasisCurves"
    )
    names = Sdf.ValueTypeNames
    _set(layer, spec, "type", names.Token, "cubic", None, uniform=True)
    _set(layer, spec, "basis", names.Token, "catmullRom", None, uniform=True)
    _set(layer, spec, "wrap", names.Token, "pinned", None, uniform=True)
    _set(layer, spec, "curveVertexCounts", names.IntArray, Vt.IntArray.FromNumpy(frame.counts), time)
    _set(layer, spec, "points", names.Point3fArray, Vt.Vec3fArray.FromNumpy(frame.points), time)
    _set(
        layer, spec, "widths", names.FloatArray, Vt.FloatArray.FromNumpy(frame.widths), time, interp="vertex"
    )
    extent = _extent(frame.points, 0.5 * frame.widths)
    _set(layer, spec, "extent", names.Float3Array, extent, time)
    _set(layer, parent, "extent", names.Float3Array, extent, time)


# ---- the job ------------------------------------------------------------------


def frame_times(stage: Usd.Stage, frames: list[int] | None) -> list[Usd.TimeCode]:
    """The frames to cook: those given, else the stage's authored range, else default time."""
    frames = frames if frames is not None else stage_frames(None, stage)
    if frames is None:
        return [Usd.TimeCode.Default()]
    return [Usd.TimeCode(f) for f in frames]


def cook(
    stage_path: str | os.PathLike[str],
    to: str,
    output: str | os.PathLike[str],
    *,
    frames: list[int] | None = None,
    voxel: float = DEFAULT_VOXEL,
    mode: str = "default",
    samples: int = 4,
    threads: int = 0,
    progress: Callable[[int], None] | None = None,
) -> Path:
    """Cook every skeleton prim of the stage to ``to`` ("mesh" or "curves") and write
    ``output`` (a layer sublayering the stage). Returns the output path.

    Everything is read and checked first: a bad prim at any frame raises a
    CelHairError before any work is done, and nothing is written.
    """
    if to not in TARGETS:
        raise CelHairError(
            f"--to {to!r} is not one of {', '.join(TARGETS)}", fix="use --to mesh or --to curves"
        )
    if not (voxel > 0 and np.isfinite(voxel)):
        raise CelHairError(
            f"--voxel {voxel!r} is not a positive size", fix="give a size in stage units, e.g. 0.001"
        )
    stage_path, output = Path(stage_path), Path(output)
    stage = open_stage(stage_path)
    file = str(stage_path)
    prims = skeleton_prims(stage)
    if not prims:
        raise CelHairError(
            "has no skeleton prims (CelHairBlobbyAPI)", file=file, fix="cook a groom or shot stage"
        )
    times = frame_times(stage, frames)
    # 1. Read and check every prim at every frame.
    skeletons: list[list[Skeletons]] = []
    to_head: list[list[np.ndarray]] = []
    for time in times:
        row = []
        for prim in prims:
            sk = read_prim(prim, time, file=file)
            check_skeletons(sk, file)
            row.append(_in_parent_space(sk, prim, time))
        skeletons.append(row)
        to_head.append([_to_head(stage, prim, time) for prim in prims] if to == "mesh" else [])
    colours = [_preview_color(prim, times[0]) for prim in prims]
    # 2. Cook.
    results: list[list[MeshFrame | CurvesFrame]] = []
    for row in skeletons:
        out_row = []
        for sk in row:
            field = Field([sk], mode=mode, threads=threads, file=file)
            out_row.append(
                cook_mesh_frame(field, voxel, threads) if to == "mesh" else cook_curves_frame(field, samples)
            )
            if progress:
                progress(1)
        results.append(out_row)
    # 3. Author and write.
    animated = times[0] != Usd.TimeCode.Default()
    time_range = (times[0].GetValue(), times[-1].GetValue()) if animated else None
    doc = f"celhair cook --to {to} of {stage_path.name}"
    layer = overlay_layer(stage, doc=doc, identifier=output.name, time_range=time_range)
    layer.subLayerPaths.append(sublayer_path(stage_path, output))
    with Sdf.ChangeBlock():
        specs = [_procedural_spec(layer, str(p.GetPath()), to, voxel, mode) for p in prims]
        for time, row, heads in zip(times, results, to_head, strict=True):
            sample_time = time.GetValue() if animated else None
            for k, (spec, frame) in enumerate(zip(specs, row, strict=True)):
                if to == "mesh":
                    _author_mesh(layer, spec, frame, sample_time, heads[k], colours[k])
                else:
                    _author_curves(layer, spec, frame, sample_time)
    return export_layer(layer, output)


def cooked_prims(stage: Usd.Stage) -> Sequence[Usd.Prim]:
    """Every celhair GenerativeProcedural prim of a stage."""
    return [
        p
        for p in stage.Traverse()
        if p.GetTypeName() == "GenerativeProcedural"
        and p.GetAttribute("proceduralSystem").Get() == PROCEDURAL_SYSTEM
    ]
