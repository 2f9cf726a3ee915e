"""Render benchmark: seconds per frame, rays per second, field evaluations and
marching steps per ray for ``paper``, ``lipschitz`` and Embree's native
``RTC_GEOMETRY_TYPE_ROUND_BEZIER_CURVE`` over the same strands (each span one
round Bezier segment of the isolated-skeleton iso radius, closest hit, no
blending: the speed of plain tubes) with the same toon shading, at 1920x1080,
1 sample per pixel, on two grooms:

- ``side-tail``: the example shot (48 skeletons x 12 nodes);
- ``full-head``: a dense groom generated here, ``HEAD_SKELETONS`` skeletons of
  ``HEAD_NODES`` nodes rooted over the head sphere's upper half.

Paper mode is too slow to run at 1080p within a benchmark on a small machine:
it renders the same camera at 1/``PAPER_SCALE`` of the resolution in each axis
and its seconds per 1080p frame are extrapolated from its rays per second over
the hair rays of the 1080p frame (marked ``extrapolated``); it is also timed
beside lipschitz on ``CROPS`` windows of the 1080p frame at its own pixel density
(``paper_on_1080p_crops``: the same rays as the 1080p frame's). Figures are ratios
against paper mode and against the native curves, measured in this run; times
exclude building the fields (reported separately). Wall and CPU seconds are both
given: on a shared machine CPU seconds (all threads) are the steadier figure, and
``load_average`` says how shared it was. ``targets`` restates the speed targets
(issues 4 and 12) against this run's figures. For the full head it also measures
adaptive antialiasing at 1080p (``--spp 4 --adaptive`` against 1 spp, and its
beauty against a uniform 4 spp render: the share of pixels off by more than
``celhair diff``'s CI threshold 0.004, allowed 0.5 %) and the editor's coarse
pass (480x270, 1 spp) in frames per second.

``surfaces_at_1/PAPER_SCALE``: the small frame without its hair (camera rays, the
surfaces, shading), timed with paper and lipschitz: both frames pay it, so paper's
frame over it is the most any marcher could reach against paper mode there
(``paper_vs_frame_without_hair_same_resolution``), and each frame less it is the
hair's part (``lipschitz_hair_vs_paper_hair_same_resolution``: the marchers alone).

``finishing``: the passes after the march (shade clean-up, outline inputs,
outlines, their fold into the Cryptomatte slots; render_frame's
``stats["finishing_seconds"]`` and ``["finishing_cpu_seconds"]``), wall and CPU
seconds each, on 1 and on 2 threads, beside the march of the same frames: the
full head at 1080p and the side tail at the editor's refined 960x540.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import ratio

RESOLUTION = (1920, 1080)
COARSE = (480, 270)
REFINED = (960, 540)  # the editor's refined viewport
PAPER_SCALE = 8
CROPS, CROP = 4, (160, 90)  # paper mode on windows of the 1080p frame, at its pixel density
HEAD_SKELETONS = 1200
HEAD_NODES = 12
REPEAT = 3  # frames per mode at 1080p, the best taken
# The same for the small frames (1/PAPER_SCALE, the crops, the coarse pass): a 5 ms
# frame on this 2-core VM took 5 to 9 ms from one run to the next, where paper
# mode's 85 ms frame hardly varied, so the best of two often caught no calm one.
SMALL_REPEAT = 5


def full_head_groom(path: Path) -> Path:
    """A dense full-head groom shot: skeletons rooted over the upper head, drooping down."""
    from celhair.examples.stage import HAIR, HEAD_RADIUS, add_hair_material, new_groom_layer, new_shot_layer
    from celhair.fileio import export_layer
    from celhair.schemas.skeleton import Skeletons, write_skeletons

    rng = np.random.default_rng(1)
    n = HEAD_SKELETONS
    i = np.arange(n) + 0.5
    z = 1.0 - 0.75 * i / n  # roots over the upper part of the sphere
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    ring = np.sqrt(1.0 - z * z)
    roots = np.stack([ring * np.cos(phi), ring * np.sin(phi), z], 1) * HEAD_RADIUS * 0.97
    s = np.linspace(0.0, 1.0, HEAD_NODES)[None, :, None]
    out = roots / np.linalg.norm(roots, axis=1, keepdims=True)
    length = rng.uniform(0.16, 0.26, n)[:, None, None]
    down = np.array([0.0, 0.0, -1.0])
    # out from the scalp, then falling: a smooth blend of the two directions
    direction = out[:, None, :] * (1.0 - s) * 0.6 + down * s
    steps = direction / np.linalg.norm(direction, axis=2, keepdims=True) * (length / (HEAD_NODES - 1))
    points = roots[:, None, :] + np.cumsum(steps, axis=1) - steps[:, :1, :]
    points += rng.normal(0.0, 0.002, points.shape) * s
    radius = np.tile(0.012 * (1.0 - 0.5 * s[0, :, 0]), n)
    sk = Skeletons(
        path=f"{HAIR}/FullHead",
        points=points.reshape(-1, 3),
        counts=np.full(n, HEAD_NODES),
        radius=radius,
        weight=np.ones(n * HEAD_NODES),
        threshold=0.35,
    )
    groom = new_groom_layer("full-head-groom.usda", "celhair benchmark: a dense full-head groom")
    write_skeletons(groom, [sk])
    add_hair_material(groom)
    shot = new_shot_layer(
        "full-head-shot.usda",
        "./groom.usda",
        "celhair benchmark shot",
        (0.25, -1.0, 1.6),
        (0.0, 0.0, 1.5),
        resolution=RESOLUTION,
    )
    export_layer(groom, path / "groom.usda")
    export_layer(shot, path / "shot.usda")
    return path / "shot.usda"


def _native_surfaces(scene, layers):
    """Embree round Bezier curves over the hair spans plus the scene's meshes."""
    from celhair._core import render as core

    surfaces = core.SurfaceScene()
    for s in scene.surfaces:
        surfaces.add_triangles(s.vertices, s.triangles, s.material, s.ids, s.normals)
    for field, layer in zip(scene.hair, layers, strict=True):
        control, segments, curve = layer.round_bezier()
        surfaces.add_round_bezier(
            control,
            segments,
            field.curve_material[curve].astype(np.int32),
            (field.id_base + curve).astype(np.uint32),
        )
    surfaces.commit()
    return surfaces


class _Timed:
    """One mode's frames (``native``: Embree's round curves; ``surfaces``: the frame
    without its hair), timed warm, as a sequence or the editor renders them: each
    frame is dropped before the next renders, so its buffers come from the ones the
    last frame freed. Fresh memory is costly here (a 1080p frame's first touch of its
    buffers took ~0.25 CPU s on this machine's VM); before, the first mode measured of
    a groom paid it on every timed frame while the next mode reused the freed buffers."""

    def __init__(self, scene, mode: str, **render_options):
        from celhair.render.renderer import RenderOptions, build_layers, build_surfaces

        start = time.perf_counter()
        if mode == "surfaces":
            self.surfaces, self.hair = build_surfaces(scene), []
        else:
            layers = build_layers(scene, "paper" if mode == "paper" else "lipschitz")
            native = mode == "native"
            self.surfaces = _native_surfaces(scene, layers) if native else build_surfaces(scene)
            self.hair = [] if native else layers
        self.build = time.perf_counter() - start
        self.scene, self.mode = scene, mode
        self.options = RenderOptions(
            mode="paper" if mode == "paper" else "lipschitz", outlines=False, **render_options
        )
        self.frame, self.wall, self.cpu = None, [], []

    def render(self) -> None:
        from celhair.render.renderer import render_frame

        self.frame = None  # its buffers freed for this frame's
        w0, c0 = time.perf_counter(), time.process_time()
        self.frame = render_frame(self.scene, self.options, layers=self.hair, surfaces=self.surfaces)
        self.cpu.append(time.process_time() - c0)
        self.wall.append(time.perf_counter() - w0)

    def warm_up(self) -> None:
        """One untimed frame (paper mode's small frames are all march: none)."""
        if self.mode != "paper":
            self.render()
            self.wall.clear()
            self.cpu.clear()

    def result(self, keep: list | None = None) -> dict:
        frame, scene = self.frame, self.scene
        if keep is not None:
            keep.append(frame)
        st = frame.stats
        rays = max(st["rays"], 1)
        seconds = min(self.wall)
        hair_pixels = int(((frame.ids > 0) & (frame.ids <= scene.hair_curve_count)).sum())
        return {
            "seconds": seconds,
            "cpu_seconds": min(self.cpu),  # all threads; steadier than wall time on a shared machine
            "build_seconds": self.build,
            "pixels": st["pixels"],
            "hair_pixels": hair_pixels,
            "marched_rays": st["rays"],
            "camera_rays_per_second": st["samples"] / seconds,
            "field_evaluations_per_ray": st["evaluations"] / rays,
            "lipschitz_bounds_per_ray": st["lipschitz"] / rays,
            "steps_per_ray": st["steps"] / rays,
            "spans_per_evaluation": st["span_visits"] / max(st["evaluations"], 1),
            "marched_rays_per_second": st["rays"] / seconds if st["rays"] else None,
            "refined_pixels": st.get("refined_pixels", 0),
        }


def _measure(scene, mode: str, repeat: int, keep: list | None = None, **render_options) -> dict:
    """Times one mode, best of ``repeat`` warm frames; ``keep`` receives the last frame."""
    timed = _Timed(scene, mode, **render_options)
    timed.warm_up()
    for _ in range(repeat):
        timed.render()
    return timed.result(keep)


def _alternate(timed: list[_Timed], repeat: int, keep: list | None = None) -> list[dict]:
    """Times several runs (modes, options) of one scene, their frames in turn (each the
    best of ``repeat``), so that the machine's drift over the run falls on each alike;
    ``keep`` receives each run's last frame."""
    for t in timed:
        t.warm_up()
    for _ in range(repeat):
        for t in timed:
            t.render()
    return [t.result(keep) for t in timed]


def _adaptive(full) -> dict:
    """--spp 4 --adaptive against 1 spp (cost, their frames in turn) and against uniform
    4 spp (quality)."""
    uniform, frames = [], []
    uni = _measure(full, "lipschitz", 1, uniform, spp=4)
    one, ada = _alternate(
        [_Timed(full, "lipschitz"), _Timed(full, "lipschitz", spp=4, adaptive=True)], REPEAT, frames
    )
    off = np.abs(frames[1].beauty - uniform[0].beauty).max(axis=-1)
    return {
        "uniform_4spp": uni,
        "adaptive_4spp": ada,
        "spp1_beside_adaptive": one,
        "adaptive_vs_1spp_cpu": ada["cpu_seconds"] / one["cpu_seconds"],
        "uniform_4spp_vs_1spp_cpu": uni["cpu_seconds"] / one["cpu_seconds"],
        "refined_percent": 100.0 * ada["refined_pixels"] / ada["pixels"],
        "percent_off_uniform_by_0.004": 100.0 * float((off > 0.004).mean()),
        "percent_off_uniform_at_all": 100.0 * float((off > 0.0).mean()),
    }


def _paper_on_crops(full, frame) -> dict:
    """Paper mode and lipschitz, their frames in turn, on ``CROPS`` windows of ``CROP``
    pixels of the 1080p frame (PinholeCamera.crop: the same rays), each centred on a
    hair pixel of ``frame`` drawn with a fixed seed. The same-resolution ratio above is
    taken at 1/``PAPER_SCALE`` of the resolution, where a packet's rays spread over
    ``PAPER_SCALE``^2 times the area and lipschitz pays more a ray than at 1080p (paper
    mode's fixed steps hardly notice): this one is the ratio on 1080p's own rays."""
    width, height = RESOLUTION
    w, h = CROP
    ys, xs = np.nonzero((frame.ids > 0) & (frame.ids <= full.hair_curve_count))
    picks = np.random.default_rng(12).choice(len(xs), CROPS, replace=False)
    windows, paper, lip = [], [], []
    for k in picks:
        x0 = int(np.clip(xs[k] - w // 2, 0, width - w))
        y0 = int(np.clip(ys[k] - h // 2, 0, height - h))
        part = dataclasses.replace(
            full, width=w, height=h, camera=full.camera.crop(x0, y0, w, h, width, height)
        )
        p, q = _alternate([_Timed(part, "paper"), _Timed(part, "lipschitz")], SMALL_REPEAT)
        windows.append([x0, y0, w, h])
        paper.append(p)
        lip.append(q)
    total = {
        mode: {key: sum(r[key] for r in runs) for key in ("seconds", "cpu_seconds", "marched_rays")}
        for mode, runs in (("paper", paper), ("lipschitz", lip))
    }
    return {
        "windows": windows,
        "paper": total["paper"],
        "lipschitz": total["lipschitz"],
        "lipschitz_vs_paper": ratio(total["paper"]["seconds"], total["lipschitz"]["seconds"]),
        "lipschitz_vs_paper_cpu": ratio(total["paper"]["cpu_seconds"], total["lipschitz"]["cpu_seconds"]),
        "per_window_cpu": [
            ratio(p["cpu_seconds"], q["cpu_seconds"]) for p, q in zip(paper, lip, strict=True)
        ],
    }


def _groom(shot: Path, name: str, extras: bool = False) -> dict:
    from celhair.fileio import open_stage
    from celhair.render.scene import read_scene

    stage = open_stage(shot)
    full = read_scene(stage, 1.0, file=str(shot), resolution=RESOLUTION)
    small = read_scene(
        stage, 1.0, file=str(shot), resolution=(RESOLUTION[0] // PAPER_SCALE, RESOLUTION[1] // PAPER_SCALE)
    )
    out = {"skeletons": full.hair_curve_count, "nodes": int(sum(h.points.shape[0] for h in full.hair))}
    frames: list = []
    lip, native = _alternate([_Timed(full, "lipschitz"), _Timed(full, "native")], REPEAT, frames)
    paper_small, lip_small, bare_small = _alternate(
        [_Timed(small, "paper"), _Timed(small, "lipschitz"), _Timed(small, "surfaces")], SMALL_REPEAT
    )
    out["paper_on_1080p_crops"] = _paper_on_crops(full, frames[0])
    # paper at 1080p, extrapolated from its marched rays per second
    paper_seconds = lip["marched_rays"] / paper_small["marched_rays_per_second"] + native["seconds"]
    out["lipschitz"] = lip
    out["native_round_bezier"] = native
    out[f"paper_at_1/{PAPER_SCALE}"] = paper_small
    out[f"lipschitz_at_1/{PAPER_SCALE}"] = lip_small
    out[f"surfaces_at_1/{PAPER_SCALE}"] = bare_small
    out["paper_seconds_per_1080p_frame_extrapolated"] = paper_seconds
    out["ratios"] = {
        "lipschitz_vs_paper_same_resolution": ratio(paper_small["seconds"], lip_small["seconds"]),
        "lipschitz_vs_paper_same_resolution_cpu": ratio(paper_small["cpu_seconds"], lip_small["cpu_seconds"]),
        "paper_vs_frame_without_hair_same_resolution": ratio(paper_small["seconds"], bare_small["seconds"]),
        "lipschitz_hair_vs_paper_hair_same_resolution": ratio(
            paper_small["seconds"] - bare_small["seconds"], lip_small["seconds"] - bare_small["seconds"]
        ),
        "lipschitz_vs_paper_1080p_crops": out["paper_on_1080p_crops"]["lipschitz_vs_paper"],
        "lipschitz_vs_paper_1080p_crops_cpu": out["paper_on_1080p_crops"]["lipschitz_vs_paper_cpu"],
        "lipschitz_vs_native_round_bezier_cpu": ratio(native["cpu_seconds"], lip["cpu_seconds"]),
        "lipschitz_vs_paper_marched_rays_per_second": lip["marched_rays_per_second"]
        / paper_small["marched_rays_per_second"],
        "lipschitz_vs_native_round_bezier": ratio(native["seconds"], lip["seconds"]),
        "paper_steps_per_lipschitz_step": paper_small["steps_per_ray"]
        / max(lip_small["steps_per_ray"], 1e-9),
        "paper_evaluations_per_lipschitz_evaluation": paper_small["field_evaluations_per_ray"]
        / max(lip_small["field_evaluations_per_ray"], 1e-9),
    }
    ratios = out["ratios"]
    out["targets"] = {
        "lipschitz_seconds_per_1080p_frame": lip["seconds"],
        "lipschitz_cpu_seconds_per_1080p_frame": lip["cpu_seconds"],
        "under_2_seconds": lip["seconds"] < 2.0,
        "lipschitz_at_least_30x_paper": ratios["lipschitz_vs_paper_same_resolution"] >= 30.0,
        "lipschitz_vs_native_cpu": ratios["lipschitz_vs_native_round_bezier_cpu"],
        "lipschitz_at_least_0.3x_native": ratios["lipschitz_vs_native_round_bezier_cpu"] >= 0.3,
        "lipschitz_at_least_0.6x_native": ratios["lipschitz_vs_native_round_bezier_cpu"] >= 0.6,
    }
    if extras:
        out["adaptive"] = _adaptive(full)
        out["targets"]["adaptive_at_most_1.5x_1spp"] = out["adaptive"]["adaptive_vs_1spp_cpu"] <= 1.5
        out["targets"]["adaptive_within_diff_ci_tolerance"] = (
            out["adaptive"]["percent_off_uniform_by_0.004"] <= 0.5
        )
        coarse = read_scene(stage, 1.0, file=str(shot), resolution=COARSE)
        out["coarse_480x270"] = _measure(coarse, "lipschitz", SMALL_REPEAT)
        out["coarse_frames_per_second"] = 1.0 / out["coarse_480x270"]["seconds"]
        out["targets"]["coarse_at_least_10_fps"] = out["coarse_frames_per_second"] >= 10.0
    print(
        f"{name}: lipschitz {lip['seconds']:.3f} s/frame, native {native['seconds']:.3f} s/frame, "
        f"paper ~{paper_seconds:.1f} s/frame (extrapolated)",
        flush=True,
    )
    return out


def _finishing(shot: Path, resolution: tuple[int, int], repeat: int = 3) -> dict:
    """One frame's finishing passes by pass (best of ``repeat``), on 1 and 2 threads."""
    from celhair.fileio import open_stage
    from celhair.render.renderer import RenderOptions, build_layers, build_surfaces, render_frame
    from celhair.render.scene import read_scene

    scene = read_scene(open_stage(shot), 1.0, file=str(shot), resolution=resolution)
    layers, surfaces = build_layers(scene, "lipschitz"), build_surfaces(scene)
    out: dict = {"resolution": f"{resolution[0]}x{resolution[1]}"}
    for threads in (1, 2):
        options = RenderOptions(threads=threads)
        stats = [render_frame(scene, options, layers=layers, surfaces=surfaces).stats for _ in range(repeat)]
        passes = stats[0]["finishing_seconds"]
        out[f"threads_{threads}"] = {
            "march_seconds": min(s["seconds"]["march"] for s in stats),
            "finishing_seconds": min(s["seconds"]["finishing"] for s in stats),
            "passes_seconds": {p: min(s["finishing_seconds"][p] for s in stats) for p in passes},
            "passes_cpu_seconds": {p: min(s["finishing_cpu_seconds"][p] for s in stats) for p in passes},
        }
    one, two = out["threads_1"], out["threads_2"]
    out["finishing_share_of_frame_2_threads"] = two["finishing_seconds"] / (
        two["finishing_seconds"] + two["march_seconds"]
    )
    out["finishing_2_threads_vs_1"] = ratio(one["finishing_seconds"], two["finishing_seconds"])
    return out


def run() -> dict:
    import celhair  # noqa: F401
    from celhair.examples import write_example

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        write_example("side-tail", tmp / "side-tail")
        (tmp / "full-head").mkdir()
        head = full_head_groom(tmp / "full-head")
        return {
            "resolution": f"{RESOLUTION[0]}x{RESOLUTION[1]}",
            "spp": 1,
            "threads": os.cpu_count(),
            "load_average": os.getloadavg()[0],
            "side-tail": _groom(tmp / "side-tail" / "shot.usda", "side-tail"),
            "full-head": _groom(head, "full-head", extras=True),
            "finishing": {
                "full-head": _finishing(head, RESOLUTION),
                "side-tail": _finishing(tmp / "side-tail" / "shot.usda", REFINED),
            },
        }
