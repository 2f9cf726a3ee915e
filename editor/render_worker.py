"""The viewport's renders, off the UI thread: celhair's own renderer (``render_frame``,
the same material, shading, outlines and head frame as ``celhair render``).

The UI thread reads the scene (USD is read there only, never while it is being
edited) and submits it; one worker thread renders the newest job. Submitting
cancels the job in flight through its ``CancelToken`` (checked before every
tile), so a stale frame stops within a few tiles and the newest one starts.
Results come back through ``on_done`` on the worker thread; the window turns
them into a queued Qt signal.

The Embree scenes of the hair fields and of the meshes are kept by content: an
edit rebuilds only the fields whose skeletons changed (a field blends its prims,
so it is the smallest part that can be rebuilt alone), and the coarse and refined
passes and camera moves reuse them all.

Passes: ``coarse`` renders at 1/``COARSE_DIVISOR`` of the resolution (drawn
scaled up), ``refined`` at full resolution, asked for once the user is idle.

Each pass keeps its last frame's march (render/rerender.py): where the next frame of
that pass differs from it in the hair alone (an edit; not a camera move), only the
tiles whose rays may reach the changed skeletons are marched again, the rest copied,
and the frame is the whole render's bit for bit.
"""

from __future__ import annotations

import dataclasses
import os
import threading
import time
from collections.abc import Callable

import numpy as np

from celhair.digest import content_digest
from celhair.render.colour import ColourPipeline
from celhair.render.image import display_rgba8
from celhair.render.renderer import (
    FrameImage,
    RenderOptions,
    build_layer,
    build_surfaces,
    changed_curves,
    rebuild_layer,
    render_frame,
)
from celhair.render.rerender import MarchRecord, plan
from celhair.render.scene import HairField, RenderScene, SurfacePiece

COARSE_DIVISOR = 4
# An edit changing more of a field's curves than this share rebuilds the field whole:
# the incremental build saves little there.
INCREMENTAL_SHARE = 0.25
RENDER_NICE = 10  # the render threads' nice value (0 = the UI thread's)


def coarse_scene(scene: RenderScene) -> RenderScene:
    """The same scene at 1/COARSE_DIVISOR of its resolution (same field of view)."""
    return dataclasses.replace(
        scene,
        width=max(1, scene.width // COARSE_DIVISOR),
        height=max(1, scene.height // COARSE_DIVISOR),
    )


def hair_digest(hair: HairField) -> bytes:
    return content_digest(
        (hair.points, hair.counts, hair.radius, hair.weight, hair.threshold, hair.spline)
        + (hair.curve_material, hair.id_base)
    )


def surfaces_digest(surfaces: list[SurfacePiece]) -> bytes:
    return content_digest(
        [v for s in surfaces for v in (s.vertices, s.triangles, s.material, s.ids, s.normals)]
    )


class StageClock:
    """Where the time of one change goes on its way to the screen: the seconds of
    consecutive stages, in order (each stage ends where the next begins, so they add
    up to the whole). The window starts one per change and the worker goes on with it
    (``celhair edit``'s benchmark reports them)."""

    def __init__(self, start: float | None = None) -> None:
        self.seconds: dict[str, float] = {}
        self._last = time.perf_counter() if start is None else start

    def mark(self, stage: str) -> None:
        """``stage`` ended now."""
        now = time.perf_counter()
        self.seconds[stage] = self.seconds.get(stage, 0.0) + now - self._last
        self._last = now

    def split(self, stage: str, parts: dict[str, float]) -> None:
        """Break the marked ``stage`` into ``parts`` (seconds measured inside it) and
        the rest, ``stage`` itself."""
        whole = self.seconds.pop(stage, 0.0)
        for name, seconds in parts.items():
            self.seconds[name] = self.seconds.get(name, 0.0) + seconds
        self.seconds[stage] = max(0.0, whole - sum(parts.values()))

    def follow(self, prefix: str) -> StageClock:
        """A clock going on from this one's last mark, its stages named ``prefix`` + stage."""
        clock = StageClock(self._last)
        clock.seconds = {prefix + k: v for k, v in self.seconds.items()}
        return clock

    @property
    def total(self) -> float:
        return sum(self.seconds.values())


@dataclasses.dataclass
class RenderJob:
    generation: int  # bumped by the window on every change
    kind: str  # "coarse" or "refined"
    scene: RenderScene
    options: RenderOptions
    submitted: float = dataclasses.field(default_factory=time.perf_counter)
    clock: StageClock = dataclasses.field(default_factory=StageClock)  # stages so far (window, worker)
    display_size: tuple[int, int] | None = None  # the size the window shows the frame at (None: its own)


@dataclasses.dataclass
class RenderResult:
    job: RenderJob
    frame: FrameImage
    rgba: np.ndarray  # (H, W, 4) uint8, display-encoded, straight alpha
    seconds: float  # from submission to the finished image
    image_seconds: float = 0.0  # march, finishing and display: the part that grows with the pixels
    display: object = None  # the frame as the window paints it (its QImage, made on this thread)
    marched_share: float = 1.0  # the share of the frame's tiles marched (below 1: a re-render)


class RenderWorker:
    """One render thread that always works on the newest job."""

    def __init__(
        self,
        on_done: Callable[[RenderResult], None],
        on_error: Callable[[RenderJob, Exception], None],
        colour: ColourPipeline | None = None,
    ) -> None:
        from celhair._core import render as core

        self._core = core
        self._on_done = on_done
        self._on_error = on_error
        self._colour = colour or ColourPipeline()
        self._lock = threading.Condition()
        self._pending: RenderJob | None = None
        self._token = None
        self._stopping = False
        self.cancelled_stats: list[dict] = []  # stats of cancelled renders (for tests and benchmarks)
        self._parts: dict[tuple, object] = {}  # content key -> built HairLayer / SurfaceScene
        self._sources: dict[tuple, HairField] = {}  # hair content key -> the arrays its layer was built from
        self._previous_keys: set = set()
        self.rebuilt_curves: list[int] = []  # per field rebuilt in part so far: its changed curves
        self.built_parts: list[str] = []  # what the last job had to build ("hair", "surfaces")
        self._records: dict[str, MarchRecord] = {}  # per pass, its last frame's march
        self.marched_shares: list[float] = []  # per finished frame, the share of its tiles marched
        self._thread = threading.Thread(target=self._run, name="celhair-viewport-render", daemon=True)
        self._thread.start()

    def submit(self, job: RenderJob) -> None:
        """Render ``job`` next, cancelling whatever is in flight."""
        with self._lock:
            self._pending = job
            if self._token is not None:
                self._token.cancel()
            self._lock.notify()

    def cancel(self) -> None:
        """Drop the pending job and cancel the one in flight."""
        with self._lock:
            self._pending = None
            if self._token is not None:
                self._token.cancel()

    def busy(self) -> bool:
        with self._lock:
            return self._pending is not None or self._token is not None

    def stop(self, timeout: float = 10.0) -> None:
        with self._lock:
            self._stopping = True
            self._pending = None
            if self._token is not None:
                self._token.cancel()
            self._lock.notify()
        self._thread.join(timeout)
        self._parts = {}  # free the Embree scenes now, not at interpreter exit
        self._sources = {}
        self._records = {}

    def _geometry(self, job: RenderJob):
        """The Embree scenes of the job's hair fields and surfaces. Each part is kept by
        its content (a digest of its arrays), so an edit rebuilds only the fields whose
        skeletons changed, and the meshes not at all; the coarse and refined passes and
        camera moves reuse everything (only the march changes with the camera and
        resolution)."""
        mode, field = job.options.mode, job.options.field
        clock = job.clock
        kept: dict[tuple, object] = {}
        sources: dict[tuple, HairField] = {}
        layers = []
        surfaces_key = ("surfaces", surfaces_digest(job.scene.surfaces))
        keys = [("hair", mode, field, hair_digest(hair)) for hair in job.scene.hair]
        clock.mark("digests")
        for hair, key in zip(job.scene.hair, keys, strict=True):
            layer = self._parts.get(key)
            if layer is None:
                layer = self._edited_layer(hair, mode, field) or build_layer(hair, mode, field)
                clock.mark("hair layers")
                clock.split("hair layers", {f"layer {k}": v for k, v in layer.build_seconds.items()})
            kept[key] = layer
            sources[key] = hair
            layers.append(layer)
        surfaces = self._parts[surfaces_key] if surfaces_key in self._parts else build_surfaces(job.scene)
        clock.mark("surfaces")
        kept[surfaces_key] = surfaces
        self._parts = kept  # parts no longer in the scene are freed here
        self._sources = sources
        self.built_parts = [k[0] for k in kept if k not in self._previous_keys]
        self._previous_keys = set(kept)
        return layers, surfaces

    def _edited_layer(self, hair: HairField, mode: str, field: str):
        """The layer of ``hair`` from the last job's layer of the same prims, rebuilding
        only the curves an edit changed (a drag moves a few: the rest of the field's
        spans and cell lists are reused); None where there is none to start from."""
        for key, old in self._sources.items():
            if key[1:3] == (mode, field) and old.prims == hair.prims and old.id_base == hair.id_base:
                changed = changed_curves(old, hair)
                if changed is None or len(changed) > INCREMENTAL_SHARE * len(hair.counts):
                    return None
                self.rebuilt_curves.append(len(changed))
                return rebuild_layer(self._parts[key], hair, changed)
        return None

    def _run(self) -> None:
        # Linux: the marcher's threads inherit this thread's nice value, so the UI
        # thread wins the CPUs whenever it has an event to handle.
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), RENDER_NICE)
        while True:
            with self._lock:
                while self._pending is None and not self._stopping:
                    self._lock.wait()
                if self._stopping:
                    return
                job, self._pending = self._pending, None
                token = self._token = self._core.CancelToken()
            try:
                job.clock.mark("queue")  # waiting for the worker (a cancelled render to stop)
                layers, surfaces = self._geometry(job)
                image_start = time.perf_counter()
                record = self._records.get(job.kind)
                tiles = plan(record, job.scene, job.options, layers, surfaces)
                frame = render_frame(
                    job.scene,
                    job.options,
                    self._colour,
                    layers=layers,
                    surfaces=surfaces,
                    cancel=token,
                    reuse=None if tiles is None else (record.buffers, tiles),
                    keep_march=True,
                )
                job.clock.mark("render")
                job.clock.split("render", frame.stats["seconds"])
                rgba = None
                if not (frame.stats["cancelled"] or token.cancelled):  # a newer job waits: drop this one
                    rgba = display_rgba8(frame.beauty, self._colour, job.options.threads)
                    job.clock.mark("display")
            except Exception as exc:  # a bad scene must not end the thread: the window reports it
                self._on_error(job, exc)
                continue
            finally:
                with self._lock:
                    self._token = None
            if rgba is None:
                self.cancelled_stats.append(dict(frame.stats, cancelled=True))
                continue
            if frame.march is not None:
                self._records[job.kind] = MarchRecord(frame.march, job.scene, job.options, layers, surfaces)
            share = 1.0 if tiles is None else float(tiles.mean())
            self.marched_shares.append(share)
            now = time.perf_counter()
            self._on_done(
                RenderResult(job, frame, rgba, now - job.submitted, now - image_start, marched_share=share)
            )
