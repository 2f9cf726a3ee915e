"""One frame: a RenderScene through the C++ marcher into image buffers.

The marcher (``render/cpp``) traces 4x4-pixel packets with Embree, marches the
hair field along the span boxes each ray crosses, composites meshes by depth
and toon-shades every hit; this module sets it up, converts the authored sRGB
material colours into the OCIO scene-linear space, and draws the outlines.

Marching parameters (world units derive from the scene so results do not depend
on its scale):

- ``paper`` mode: fixed step = ``PAPER_STEP`` x the thinnest iso radius of the
  groom, ``BISECTION_STEPS`` halvings, forward
  differences of ``NORMAL_DELTA`` x the thinnest iso radius (eq. 17).
- ``lipschitz`` mode (default): each hit within ``TOLERANCE_PX`` of a pixel of the
  first surface crossing along its ray (its normal the field's gradient there).

Which field is marched is a separate choice, ``field`` (``--field``), the same in
both modes:

- ``skeleton`` (default): one primitive per skeleton curve, D the distance to the
  whole curve (procedurals' ``primitive="curve"``): an isolated skeleton is a
  smooth tube of its interpolated radius; skeletons blend with each other.
- ``span``: eq. 9 read literally, one kernel per span (procedurals'
  ``primitive="span"``): the two spans meeting at a node both reach a point near
  it, so an isolated skeleton bulges at its nodes, as ``cook --mode paper`` shows.

``--mode paper --field span`` is the paper's exact pipeline (its distance method
of section 6.2.1, its field, fixed steps and bisection, eq. 17 normals);
``--mode paper`` alone marches the paper's way through the default field, which
is what the paper-versus-lipschitz comparisons use.

The paper gives no step size. 0.02 of the thinnest iso radius is the coarsest
that matches the lipschitz images on the examples (IoU >= 0.999): at 0.05 and
0.1 rays grazing the thin tips step over them (they cross a tube along a chord
shorter than the step).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from celhair.errors import CelHairError
from celhair.render.camera import PinholeCamera
from celhair.render.colour import ColourPipeline, shared_pipeline
from celhair.render.cryptomatte import fold_outlines
from celhair.render.outlines import apply_outlines
from celhair.render.scene import HairField, RenderScene
from celhair.render.shade_regions import clean_shade_regions, lit_classes

MODES = ("lipschitz", "paper")
FIELDS = {"skeleton": "curve", "span": "span"}  # --field: procedurals' primitive
PAPER_STEP = 0.02
BISECTION_STEPS = 20
NORMAL_DELTA = 1e-3
TOLERANCE_PX = 0.4


MAX_SPP = 4096  # samples per pixel (--help states it)


@dataclasses.dataclass(frozen=True)
class RenderOptions:
    mode: str = "lipschitz"
    field: str = "skeleton"  # FIELDS
    spp: int = 1
    # 1 sample per pixel, then ``spp`` only where neighbours differ (render/cpp/renderer.hpp)
    adaptive: bool = False
    threads: int = 0  # 0: every CPU the process may use (affinity, cgroup quota)
    seed: int = 0
    outlines: bool = True
    clean_shade: bool = True  # render/shade_regions.py: no shade specks
    # The per-sample id coverage of the Cryptomatte layers (FrameImage.coverage); the
    # viewport shows none and renders without it (7-13 % of its march at 1 spp).
    cryptomatte: bool = True


@dataclasses.dataclass
class FrameImage:
    """The buffers of one rendered frame (row 0 at the top)."""

    beauty: np.ndarray  # (H, W, 4) premultiplied scene-linear RGBA
    normal: np.ndarray  # (H, W, 3)
    position: np.ndarray  # (H, W, 3)
    depth: np.ndarray  # (H, W), +inf where empty
    ids: np.ndarray  # (H, W) uint32, 0 where empty
    intensity: np.ndarray  # (H, W, 4) I_specular, I_diffuse, I_latitude, I_longitude
    material: np.ndarray  # (H, W) int32, -1 where empty
    outline: np.ndarray  # (H, W) outline coverage
    stats: dict
    # Per pixel, ids hit and their coverage (outlines included, summing to alpha):
    # (H, W, kCoverageSlots) uint32 and float32, id 0 = unused slot.
    coverage_ids: np.ndarray | None = None
    coverage: np.ndarray | None = None
    lit: np.ndarray | None = None  # (H, W) bool, the lit class of eq. 26 as the beauty shows it
    # The march's own buffers before the finishing passes (render_frame's keep_march),
    # from which a re-render copies the tiles an edit cannot reach (render/rerender.py).
    march: dict | None = None

    @property
    def alpha(self) -> np.ndarray:
        return self.beauty[..., 3]


def core_materials(scene: RenderScene, colour: ColourPipeline) -> list:
    """The scene's materials as the marcher's ToonMaterial values (colours scene linear)."""
    from celhair._core import render as core

    out = []
    for m in scene.materials:
        spec, diff, shade = colour.to_linear(
            np.array([m.c_specular, m.c_diffuse, m.c_shade], dtype=np.float32)
        )
        out.append(
            core.ToonMaterial(
                t_specular=m.t_specular, t_diffuse=m.t_diffuse, c_specular=spec, c_diffuse=diff, c_shade=shade
            )
        )
    return out


def core_camera(camera: PinholeCamera):
    """The marcher's Camera value of a PinholeCamera."""
    from celhair._core import render as core

    return core.Camera(
        origin=camera.origin,
        right=camera.right,
        up=camera.up,
        back=camera.back,
        tan_x=camera.tan_x,
        tan_y=camera.tan_y,
        offset_x=camera.offset_x,
        offset_y=camera.offset_y,
        near_clip=camera.near,
        far_clip=camera.far,
    )


def object_ids(scene: RenderScene, ids: np.ndarray, threads: int = 0) -> np.ndarray:
    """Per pixel (any shape of uint32 ids), the index of the prim that the id belongs
    to (-1 where empty), int64: in C++ on ``threads``, with no per-pixel temporaries
    (a 1080p frame: 16.7 -> 3.1 ms on one thread against a numpy table lookup)."""
    from celhair._core import render as core

    firsts = [first for first, _, _ in scene.ids] or [1]
    flat = np.ascontiguousarray(ids, dtype=np.uint32).reshape(-1)
    return core.object_ids(flat, firsts, threads).reshape(np.shape(ids))


def id_materials(scene: RenderScene) -> np.ndarray:
    """Per id (0..max), the index of its material (-1 for id 0)."""
    count = 1 + sum(n for _, n, _ in scene.ids)
    lut = np.full(count, -1, dtype=np.int64)
    for h in scene.hair:
        lut[h.id_base : h.id_base + len(h.counts)] = h.curve_material
    for s in scene.surfaces:
        if len(s.ids):
            lut[s.ids[0]] = s.material[0]
    return lut


def build_layer(hair: HairField, mode: str, field: str = "skeleton"):
    """The C++ hair layer of one blended field: ``mode`` picks the distance method
    (paper: section 6.2.1), ``field`` the summed primitives (FIELDS)."""
    from celhair._core import render as core

    return core.HairLayer(
        hair.points,
        hair.counts,
        hair.radius,
        hair.weight,
        hair.threshold,
        hair.spline,
        "paper" if mode == "paper" else "exact",
        FIELDS[field],
        hair.curve_material,
        hair.id_base,
    )


def changed_curves(old: HairField, new: HairField) -> np.ndarray | None:
    """The curves (uint32 indices) whose nodes differ between two versions of one
    field, or None where they are not comparable (other node counts or spline)."""
    if old.spline != new.spline or not np.array_equal(old.counts, new.counts):
        return None
    differs = (old.points != new.points).any(axis=1) | (old.radius != new.radius) | (old.weight != new.weight)
    curve = np.repeat(np.arange(len(new.counts), dtype=np.uint32), new.counts)
    return np.unique(curve[differs])


def rebuild_layer(layer, new: HairField, changed: np.ndarray):
    """``layer`` as the layer of ``new``, rebuilding only the curves ``changed``
    (changed_curves of the arrays ``layer`` was built from and ``new``): renders
    exactly as build_layer(new), HairLayer.with_changed_curves."""
    return layer.with_changed_curves(
        new.points,
        new.counts,
        new.radius,
        new.weight,
        new.threshold,
        changed,
        new.curve_material,
        new.id_base,
    )


def build_layers(scene: RenderScene, mode: str, field: str = "skeleton"):
    """The C++ hair layers of a scene, one per blended field (build_layer)."""
    return [build_layer(h, mode, field) for h in scene.hair]


def build_surfaces(scene: RenderScene):
    from celhair._core import render as core

    if not scene.surfaces:
        return None
    surfaces = core.SurfaceScene()
    for s in scene.surfaces:
        surfaces.add_triangles(s.vertices, s.triangles, s.material, s.ids, s.normals)
    surfaces.commit()
    return surfaces


def march_settings(scene: RenderScene, mode: str):
    """The marcher's MarchSettings: world-unit steps derived from the scene (module docstring)."""
    from celhair._core import render as core

    iso = scene.min_iso_radius()
    if not math.isfinite(iso):
        iso = 1e-3
    pixel = 2.0 * scene.camera.tan_x / scene.width  # pixel footprint per unit distance
    return core.MarchSettings(
        mode=mode,
        paper_step=PAPER_STEP * iso,
        bisection_steps=BISECTION_STEPS,
        normal_delta=NORMAL_DELTA * iso,
        tolerance=TOLERANCE_PX * pixel,
    )


class _PassClock:
    """Wall and CPU seconds (process_time: every thread of the process) of each
    finishing pass, lap by lap, for ``stats["finishing_seconds"]`` and
    ``stats["finishing_cpu_seconds"]``."""

    def __init__(self) -> None:
        self.wall: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self._wall, self._cpu = time.perf_counter(), time.process_time()

    def lap(self, name: str) -> None:
        wall, cpu = time.perf_counter(), time.process_time()
        self.wall[name], self.cpu[name] = wall - self._wall, cpu - self._cpu
        self._wall, self._cpu = wall, cpu

    def into(self, stats: dict) -> None:
        stats["finishing_seconds"], stats["finishing_cpu_seconds"] = dict(self.wall), dict(self.cpu)


MARCH_BUFFERS = ("beauty", "normal", "position", "depth", "ids", "intensity", "material")


def render_frame(
    scene: RenderScene,
    options: RenderOptions = RenderOptions(),
    colour: ColourPipeline | None = None,
    *,
    layers=None,
    surfaces=None,
    cancel=None,
    reuse: tuple[dict, np.ndarray] | None = None,
    keep_march: bool = False,
) -> FrameImage:
    """Render ``scene`` into a FrameImage. ``layers``/``surfaces`` may be passed
    prebuilt (build_layers, build_surfaces) to time the marching alone. A
    ``_core.render.CancelToken`` in ``cancel`` stops the render between tiles
    (``stats["cancelled"]``; the image is then partial, with no finishing passes:
    no outlines, shade clean-up or ``lit``). ``stats["seconds"]`` splits the frame's
    wall time into march and finishing; ``stats["finishing_seconds"]`` (wall) and
    ``stats["finishing_cpu_seconds"]`` (all threads) split the finishing by pass:
    shade (clean-up and lit classes), outline_inputs (object per pixel, line
    colours), outlines, fold (into the Cryptomatte slots). ``reuse`` (a frame's
    ``march`` buffers, the (tiles_y, tiles_x) tiles to march: rerender.plan) marches
    those tiles alone and copies the rest (1 spp, no id coverage); ``keep_march``
    keeps this frame's march buffers in ``FrameImage.march`` for that."""
    from celhair._core import render as core

    started = time.perf_counter()
    if options.mode not in MODES:
        raise CelHairError(f"unknown mode {options.mode!r}", fix=f"choose one of: {', '.join(MODES)}")
    if options.field not in FIELDS:
        raise CelHairError(f"unknown field {options.field!r}", fix=f"choose one of: {', '.join(FIELDS)}")
    if not 1 <= options.spp <= MAX_SPP:
        raise CelHairError(f"--spp {options.spp} must be 1 to {MAX_SPP}", fix=f"pass --spp 1 to {MAX_SPP}")
    colour = colour or shared_pipeline()
    h, w = scene.height, scene.width
    materials = core_materials(scene, colour)
    layers = build_layers(scene, options.mode, options.field) if layers is None else layers
    surfaces = build_surfaces(scene) if surfaces is None else surfaces
    out = core.render(
        layers,
        surfaces,
        core_camera(scene.camera),
        march_settings(scene, options.mode),
        w,
        h,
        options.spp,
        lights=np.ascontiguousarray(scene.lights, dtype=np.float32),
        head=np.ascontiguousarray(scene.head, dtype=np.float32),
        materials=materials,
        threads=options.threads,
        seed=options.seed,
        adaptive=options.adaptive,
        objects=[first for first, _, _ in scene.ids],
        coverage=options.cryptomatte or (options.outlines and options.spp > 1),  # thin outlines read it
        cancel=cancel,
        previous=None if reuse is None else reuse[0],
        tiles=None if reuse is None else np.ascontiguousarray(reuse[1], dtype=np.uint8),
    )
    marched = time.perf_counter()
    beauty, normal, position, depth = out["beauty"], out["normal"], out["position"], out["depth"]
    ids, intensity, material, stats = out["ids"], out["intensity"], out["material"], out["stats"]
    # (the finishing passes write into the beauty alone)
    march = {k: out[k] for k in MARCH_BUFFERS} | {"beauty": beauty.copy()} if keep_march else None
    coverage_ids, coverage = out.get("coverage_ids"), out.get("coverage")
    outline = np.zeros((h, w), np.float32)
    clock = _PassClock()

    def dropped() -> FrameImage | None:
        """Cancelled during the march or a finishing pass: the partial frame as it is
        (whoever cancelled drops it), with no more finishing passes."""
        if not (stats["cancelled"] or (cancel is not None and cancel.cancelled)):
            return None
        partial = dict(stats, cancelled=True)
        partial["seconds"] = {"march": marched - started, "finishing": time.perf_counter() - marched}
        clock.into(partial)
        return FrameImage(beauty, normal, position, depth, ids, intensity, material, outline, partial)

    if (frame := dropped()) is not None:
        return frame
    lit = (
        clean_shade_regions(beauty, intensity, material, materials, options.threads)
        if options.clean_shade
        else lit_classes(intensity, material, [m.t_diffuse for m in materials])
    )
    clock.lap("shade")
    if (frame := dropped()) is not None:
        return frame
    if options.outlines:
        settings = [
            (m.outline, m.outline_width, colour.to_linear(np.array(m.outline_color, np.float32)))
            for m in scene.materials
        ]
        thin = options.spp > 1
        obj, id_material = object_ids(scene, ids, options.threads), id_materials(scene) if thin else None
        clock.lap("outline_inputs")
        outline, owner = apply_outlines(
            beauty,
            depth,
            normal,
            position,
            ids,
            obj,
            material,
            settings,
            pixel_angle=2.0 * scene.camera.tan_x / scene.width,
            camera_origin=scene.camera.origin,
            coverage_ids=coverage_ids if thin else None,
            coverage=coverage if thin else None,
            id_material=id_material,
            threads=options.threads,
        )
        clock.lap("outlines")
        if options.cryptomatte:
            fold_outlines(coverage_ids, coverage, outline, owner, options.threads)
        clock.lap("fold")
        if (frame := dropped()) is not None:
            return frame
    stats = dict(stats)
    # Wall-clock seconds of the march (set-up, layers built here and the C++ render)
    # and of the finishing passes (shade clean-up, outlines, their Cryptomatte fold).
    stats["seconds"] = {"march": marched - started, "finishing": time.perf_counter() - marched}
    clock.into(stats)
    stats["pixels"] = w * h
    if options.adaptive and options.spp > 1:
        stats["samples"] = w * h + stats["refined_pixels"] * options.spp
    else:
        stats["samples"] = w * h * options.spp + (w * h if options.spp > 1 else 0)
    if not options.cryptomatte:
        coverage_ids = coverage = None
    return FrameImage(
        beauty,
        normal,
        position,
        depth,
        ids,
        intensity,
        material,
        outline,
        stats,
        coverage_ids,
        coverage,
        lit,
        march,
    )
