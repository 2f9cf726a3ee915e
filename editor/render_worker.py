"""The viewport's renders, off the UI thread: celhair's own renderer (``render_frame``,
the same material, shading, outlines and head frame as ``celhair render``).

The UI thread reads the scene (USD is read there only, never while it is being
edited) and submits it; one worker thread renders the newest job. Submitting
cancels the job in flight through its ``CancelToken`` (checked before every
tile), so a stale frame stops within a few tiles and the newest one starts.
Results come back through ``on_done`` on the worker thread; the window turns
them into a queued Qt signal.

The Embree scenes of the hair and meshes are built once per scene content and
reused by the coarse and refined passes and by camera moves.

Passes: ``coarse`` renders at 1/``COARSE_DIVISOR`` of the resolution (drawn
scaled up), ``refined`` at full resolution, asked for once the user is idle.
"""

from __future__ import annotations

import dataclasses
import os
import threading
import time
from collections.abc import Callable

import numpy as np

from celhair.render.colour import ColourPipeline
from celhair.render.image import display_pixels
from celhair.render.renderer import FrameImage, RenderOptions, build_layers, build_surfaces, render_frame
from celhair.render.scene import RenderScene

COARSE_DIVISOR = 4
RENDER_NICE = 10  # the render threads' nice value (0 = the UI thread's)


def coarse_scene(scene: RenderScene) -> RenderScene:
    """The same scene at 1/COARSE_DIVISOR of its resolution (same field of view)."""
    return dataclasses.replace(
        scene,
        width=max(1, scene.width // COARSE_DIVISOR),
        height=max(1, scene.height // COARSE_DIVISOR),
    )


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
        self._built: tuple | None = None  # (key, layers, surfaces) of the last scene content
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
        self._built = None  # free the Embree scenes now, not at interpreter exit

    def _geometry(self, job: RenderJob):
        """The Embree scenes of the job's hair and surfaces, built once per scene content:
        coarse and refined passes and camera moves share the same lists, so they reuse
        them (only the march changes with the camera and resolution)."""
        key = (id(job.scene.hair), id(job.scene.surfaces), job.options.mode)
        if self._built is None or self._built[0] != key:
            # the scene objects are kept with the key, so their ids cannot be reused meanwhile
            self._built = (
                key,
                build_layers(job.scene, job.options.mode),
                build_surfaces(job.scene),
                job.scene,
            )
        return self._built[1], self._built[2]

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
                    rgba = (display_pixels(frame.beauty, self._colour) * 255.0 + 0.5).astype(np.uint8)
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
