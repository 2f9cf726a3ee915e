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
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import threading
import time
from collections.abc import Callable

import numpy as np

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


def _digest(values) -> bytes:
    """A digest of arrays and plain values, to tell built parts apart by content."""
    h = hashlib.blake2b(digest_size=16)
    for v in values:
        if isinstance(v, np.ndarray):
            h.update(str((v.dtype, v.shape)).encode())
            h.update(np.ascontiguousarray(v).data)
        else:
            h.update(repr(v).encode())
    return h.digest()


def hair_digest(hair: HairField) -> bytes:
    return _digest(
        (hair.points, hair.counts, hair.radius, hair.weight, hair.threshold, hair.spline)
        + (hair.curve_material, hair.id_base)
    )


def surfaces_digest(surfaces: list[SurfacePiece]) -> bytes:
    return _digest([v for s in surfaces for v in (s.vertices, s.triangles, s.material, s.ids, s.normals)])


@dataclasses.dataclass
class RenderJob:
    generation: int  # bumped by the window on every change
    kind: str  # "coarse" or "refined"
    scene: RenderScene
    options: RenderOptions
    submitted: float = dataclasses.field(default_factory=time.perf_counter)


@dataclasses.dataclass
class RenderResult:
    job: RenderJob
    frame: FrameImage
    rgba: np.ndarray  # (H, W, 4) uint8, display-encoded, straight alpha
    seconds: float  # from submission to the finished image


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

    def _geometry(self, job: RenderJob):
        """The Embree scenes of the job's hair fields and surfaces. Each part is kept by
        its content (a digest of its arrays), so an edit rebuilds only the fields whose
        skeletons changed, and the meshes not at all; the coarse and refined passes and
        camera moves reuse everything (only the march changes with the camera and
        resolution)."""
        mode, field = job.options.mode, job.options.field
        kept: dict[tuple, object] = {}
        sources: dict[tuple, HairField] = {}
        layers = []
        for hair in job.scene.hair:
            key = ("hair", mode, field, hair_digest(hair))
            layer = self._parts.get(key)
            if layer is None:
                layer = self._edited_layer(hair, mode, field) or build_layer(hair, mode, field)
            kept[key] = layer
            sources[key] = hair
            layers.append(layer)
        key = ("surfaces", surfaces_digest(job.scene.surfaces))
        surfaces = self._parts[key] if key in self._parts else build_surfaces(job.scene)
        kept[key] = surfaces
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
                layers, surfaces = self._geometry(job)
                frame = render_frame(
                    job.scene, job.options, self._colour, layers=layers, surfaces=surfaces, cancel=token
                )
                rgba = None
                if not frame.stats["cancelled"]:
                    rgba = display_rgba8(frame.beauty, self._colour, job.options.threads)
            except Exception as exc:  # a bad scene must not end the thread: the window reports it
                self._on_error(job, exc)
                continue
            finally:
                with self._lock:
                    self._token = None
            if frame.stats["cancelled"]:
                self.cancelled_stats.append(frame.stats)
                continue
            self._on_done(RenderResult(job, frame, rgba, time.perf_counter() - job.submitted))
