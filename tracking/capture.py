"""The capture loop: depth frames and HID events in, finished strokes out.

Per frame: apply the HID events stamped up to the frame's time (pedal / 3D
mouse buttons, keyboard keys, unplugs, 3D mouse motion nudging the
calibration), detect the fingertips (section 9.1), label and smooth them, and
feed the node (midpoint, half distance, through the calibration into the
strokes' parent space) to the stroke in progress.

Triggers, in order of preference:

* ``hid``: a pedal's left/middle or a 3D mouse's button 1 held down draws; the
  pedal's right or the mouse's button 2 undoes the last stroke of the session.
  An unplugged device ends the stroke it was drawing and the stroke is kept.
* ``keyboard`` (an interactive terminal, no HID device): space starts and ends a
  stroke, ``u`` undoes the last one, ``q`` quits.
* ``headless`` (replays without recorded triggers): a stroke runs while two
  fingertips are seen and ends when they have been lost for ``lost_frames``
  frames.
"""

from __future__ import annotations

import dataclasses
import queue
import sys
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from celhair.tracking.calibration import Calibration
from celhair.tracking.depth_frame import DepthFrame
from celhair.tracking.fingertips import Detection, FingertipParams, detect_fingertips
from celhair.tracking.hid_devices import KNOWN_DEVICES, DeviceState
from celhair.tracking.hid_events import HidEvent
from celhair.tracking.strokes import Stroke, StrokeBuilder
from celhair.tracking.tip_tracker import SmoothingParams, TipTracker
from celhair.xform import uniform_scale

KEYBOARD = "keyboard"


@dataclasses.dataclass
class CaptureParams:
    fingertips: FingertipParams = dataclasses.field(default_factory=FingertipParams)
    smoothing: SmoothingParams = dataclasses.field(default_factory=SmoothingParams)
    spacing: float = 0.01  # metres between nodes
    min_nodes: int = 2
    lost_frames: int = 3
    nudge: bool = True  # 3D mouse motion moves the calibration


class EventFeed:
    """HID events in time order: a recorded list, or a live queue drained per frame."""

    def __init__(self, recorded: Iterable[HidEvent] = (), live: queue.Queue | None = None) -> None:
        self.pending = sorted(recorded, key=lambda e: e.time)
        self.live = live

    def until(self, time: float) -> list[HidEvent]:
        if self.live is not None:
            while True:
                try:
                    self.pending.append(self.live.get_nowait())
                except queue.Empty:
                    break
            self.pending.sort(key=lambda e: e.time)
            out, self.pending = self.pending, []
            return out
        k = 0
        while k < len(self.pending) and self.pending[k].time <= time:
            k += 1
        out, self.pending = self.pending[:k], self.pending[k:]
        return out


class Capture:
    """Turns frames and events into strokes (see the module docstring)."""

    def __init__(
        self,
        calibration: Calibration,
        parent_to_world: np.ndarray,
        params: CaptureParams | None = None,
        *,
        devices: Iterable[str] = (),
        keyboard: bool = False,
        meters_per_unit: float = 1.0,
        say: Callable[[str], None] | None = None,
    ) -> None:
        self.params = params or CaptureParams()
        self.calibration = calibration
        self.world_to_parent = np.linalg.inv(np.asarray(parent_to_world, dtype=np.float64))
        self.states = {key: DeviceState(KNOWN_DEVICES[key]) for key in devices if key in KNOWN_DEVICES}
        self.keyboard = keyboard
        self.mode = "hid" if self.states else (KEYBOARD if keyboard else "headless")
        self.tracker = TipTracker(self.params.smoothing)
        self.builder = StrokeBuilder(self.params.spacing, self.params.min_nodes, meters_per_unit)
        self.strokes: list[Stroke] = []
        self.key_drawing = False
        self.quit = False
        self.lost = 0
        self.last_time: float | None = None
        self.say = say or (lambda line: print(line, file=sys.stderr))

    # ---- events -----------------------------------------------------------------

    def _finish(self) -> None:
        stroke = self.builder.finish()
        if stroke is not None:
            self.strokes.append(stroke)
            self.say(f"celhair track: stroke {len(self.strokes)}: {len(stroke)} nodes")

    def _undo(self) -> None:
        if self.builder.active:
            self.builder.current = None
            self.say("celhair track: stroke in progress discarded")
        elif self.strokes:
            self.strokes.pop()
            self.say(f"celhair track: undid stroke {len(self.strokes) + 1}")

    def apply(self, event: HidEvent) -> None:
        if event.device == KEYBOARD:
            key = event.report[:1]
            if key == b" ":
                self.key_drawing = not self.key_drawing
            elif key == b"u":
                self._undo()
            elif key == b"q":
                self.quit = True
            return
        state = self.states.get(event.device)
        if state is None:
            return
        if event.unplugged:
            drawing = state.drawing
            del self.states[event.device]
            if drawing or (self.builder.active and not any(s.drawing for s in self.states.values())):
                self._finish()
            if not self.states:
                self.mode = KEYBOARD if self.keyboard else "stopped"
            return
        pressed, _ = state.update(event.report)
        if pressed & state.model.undo_mask:
            self._undo()

    def _want_drawing(self, seen: bool) -> bool:
        if self.mode == "hid":
            return any(s.drawing for s in self.states.values())
        if self.mode == KEYBOARD:
            return self.key_drawing
        if self.mode == "headless":
            self.lost = 0 if seen else self.lost + 1
            return seen or (self.builder.active and self.lost < self.params.lost_frames)
        return False

    def _nudge(self, dt: float) -> None:
        for state in self.states.values():
            if state.model.is_mouse and not state.drawing and self.params.nudge:
                motion = state.motion()
                if np.any(motion != 0):
                    self.calibration = self.calibration.nudged(motion, dt)

    # ---- frames -----------------------------------------------------------------

    def to_parent(self, camera_points: np.ndarray) -> np.ndarray:
        world = self.calibration.apply(camera_points)
        return world @ self.world_to_parent[:3, :3] + self.world_to_parent[3, :3]

    def radius_scale(self) -> float:
        m = self.calibration.matrix[:3, :3] @ self.world_to_parent[:3, :3]
        return uniform_scale(m)

    def step(self, frame: DepthFrame, events: Iterable[HidEvent] = ()) -> Detection:
        """Process one frame and the events stamped up to its time."""
        for event in events:
            self.apply(event)
        dt = 0.0 if self.last_time is None else max(0.0, frame.time - self.last_time)
        self.last_time = frame.time
        self._nudge(dt)
        detection = detect_fingertips(frame, self.params.fingertips)
        smoothed = self.tracker.update([t.position for t in detection.tips])
        seen = detection.both_seen
        want = self._want_drawing(seen)
        if want and not self.builder.active:
            self.builder.start(frame.index)
        elif not want and self.builder.active:
            self._finish()
        if self.builder.active and seen and smoothed[1] is not None and smoothed[2] is not None:
            mid = 0.5 * (smoothed[1] + smoothed[2])
            radius = 0.5 * float(np.linalg.norm(smoothed[1] - smoothed[2]))
            self.builder.add(frame.index, self.to_parent(mid), radius * self.radius_scale(), mid)
        return detection

    def end(self) -> list[Stroke]:
        """Finish the stroke in progress (kept) and return every stroke."""
        if self.builder.active:
            self._finish()
        return self.strokes

    def current_camera_points(self) -> list[np.ndarray]:
        return list(self.builder.current.camera_points) if self.builder.current else []


def preview_name(folder: Path, frame: DepthFrame) -> Path:
    return folder / f"frame_{frame.index:06d}.png"


@dataclasses.dataclass
class CaptureRun:
    """What a run of the loop gives: the finished strokes and the frames seen."""

    strokes: list[Stroke]
    frames: int
    interrupted: bool = False


def run_capture(
    capture: Capture,
    source,
    feed: EventFeed,
    *,
    preview: Path | None = None,
    recorder=None,
    max_frames: int = 0,
    readers: Iterable = (),
    say: Callable[[str], None] = lambda line: print(line, file=sys.stderr),
) -> CaptureRun:
    """Run the capture loop over ``source``'s frames until it ends, ``capture.quit``
    or ``max_frames`` (0: all), writing a preview PNG per frame into ``preview`` and
    every frame and event to ``recorder`` (a ``SessionWriter``). Ctrl-C keeps the
    strokes so far. The source, the HID ``readers`` and an unfinished recording
    are closed whatever happens."""
    import time

    from tqdm import tqdm

    from celhair.tracking.preview import render_preview, write_png

    frames, interrupted = 0, False
    try:
        total = len(source) if hasattr(source, "__len__") else None
        progress = tqdm(source, total=total, desc="track", unit="frame", disable=None, file=sys.stderr)
        for frame in progress:
            if source.live:
                frame.time = time.monotonic()
            events = feed.until(frame.time)
            if recorder is not None:
                frame = recorder.add_frame(frame)  # track what is stored, so replays match
                for event in events:
                    recorder.add_event(event)
            detection = capture.step(frame, events)
            if preview is not None:
                write_png(
                    render_preview(frame, detection, capture.current_camera_points()),
                    preview_name(preview, frame),
                )
            frames += 1
            if capture.quit or (max_frames and frames >= max_frames):
                break
        strokes = capture.end()
        if recorder is not None:
            say(f"celhair track: recorded {frames} frames to {recorder.close()}")
            recorder = None
    except KeyboardInterrupt:
        strokes = capture.end()
        interrupted = True
        say("celhair track: interrupted; keeping the strokes so far")
    finally:
        if recorder is not None:
            recorder.abort()
        for reader in readers:
            reader.stop()
        source.close()
    return CaptureRun(strokes, frames, interrupted)
