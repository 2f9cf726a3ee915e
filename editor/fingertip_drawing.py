"""Drawing skeletons with two fingertips in front of a depth camera (paper section 9.1),
into the editor's Session.

The capture is ``celhair track``'s own (``tracking.capture.Capture``): the same
sources (``seq:``, ``realsense``, ``session:``, ``synthetic``, ``kinect``), the
same fingertip detection, smoothing, triggers and node spacing, and the same
calibration (a ``TrackingSpace`` prim of the stage, else the default that puts
the working point at the strokes' parent: the first skeleton prim's parent, as
``celhair track`` has it). Strokes are made in world space and each finished
one is committed as one undoable ``Session.new_skeleton`` on a skeleton prim
(default: the first), so it blends with that prim's hair. Node = midpoint of the
tips, radius = half their distance.

Triggers: a recorded session replays its pedal / 3D-mouse events; a live source
draws while an attached pedal or 3D mouse button is held (read as ``celhair
track`` reads them), else while the space bar (``toggle_drawing``) says so; a
replay without triggers draws while the space bar says so when ``space_bar`` is
set (the window's dock), else while both tips are seen (``celhair track``'s
headless mode, for scripts).
"""

from __future__ import annotations

import queue
import time
from collections.abc import Callable

import numpy as np
from pxr import UsdGeom

from celhair.editor.session import NodeRef, Session
from celhair.tracking import calibration as calib
from celhair.tracking.capture import KEYBOARD, Capture, CaptureParams, EventFeed
from celhair.tracking.depth_frame import DepthFrame
from celhair.tracking.depth_source import open_source
from celhair.tracking.fingertips import Detection
from celhair.tracking.hid_events import HidEvent
from celhair.tracking.hid_reader import open_known_devices
from celhair.tracking.session_file import SessionSource
from celhair.tracking.strokes import Stroke


class FingertipDrawing:
    """A depth source driving strokes into ``session`` (see the module docstring)."""

    def __init__(
        self,
        session: Session,
        source: str,
        *,
        prim_path: str | None = None,
        params: CaptureParams | None = None,
        say: Callable[[str], None] | None = None,
        space_bar: bool = False,
    ) -> None:
        self.session = session
        self.prim_path = prim_path or session.skeleton_paths()[0]
        stage = session.stage
        self.calibration = calib.from_stage(stage, session.time) or calib.default_calibration(
            self._parent_to_world(), UsdGeom.GetStageMetersPerUnit(stage)
        )
        self.source = open_source(source)
        self.live_events: queue.Queue | None = None
        self.readers = []  # live pedal / 3D mouse readers
        devices, keyboard = [], False
        if isinstance(self.source, SessionSource):
            devices = self.source.devices
            keyboard = any(e.device == KEYBOARD for e in self.source.events)
        elif self.source.live:
            self.live_events, keyboard = queue.Queue(), True
            self.readers = open_known_devices(self.live_events, say or (lambda line: None))
            devices = [reader.model.key for reader in self.readers]
        if space_bar and not devices and not keyboard:  # a replay without triggers of its own
            self.live_events, keyboard = queue.Queue(), True
        self.feed = EventFeed(self.source.events, self.live_events)
        self.capture = Capture(
            self.calibration,
            np.eye(4),  # strokes in world space; the Session puts them in the prim's space
            params,
            devices=devices,
            keyboard=keyboard,
            meters_per_unit=UsdGeom.GetStageMetersPerUnit(stage),
            say=say or (lambda line: None),
        )
        self.taken = 0
        self.frames = iter(self.source)

    def _parent_to_world(self) -> np.ndarray:
        prim = self.session.stage.GetPrimAtPath(self.prim_path).GetParent()
        return np.array(
            UsdGeom.XformCache(self.session.time).GetLocalToWorldTransform(prim), dtype=np.float64
        )

    @property
    def space_bar(self) -> bool:
        """Whether the space bar starts and ends strokes of this source."""
        return self.live_events is not None and self.capture.keyboard

    def toggle_drawing(self) -> None:
        """The space bar: start or end a stroke (see ``space_bar``)."""
        if self.space_bar:
            self.live_events.put(HidEvent(time.monotonic(), KEYBOARD, b" "))

    def next_frame(self) -> DepthFrame | None:
        """The next frame of the source (None at its end); safe off the UI thread."""
        frame = next(self.frames, None)
        if frame is not None and self.source.live:
            frame.time = time.monotonic()
        return frame

    def step(self, frame: DepthFrame) -> Detection:
        """Detect, smooth and grow the stroke in progress (no USD is touched: off-thread safe)."""
        return self.capture.step(frame, self.feed.until(frame.time))

    def live_stroke(self) -> np.ndarray:
        """World points of the stroke growing now, (K, 3)."""
        current = self.capture.builder.current
        return np.array(current.points).reshape(-1, 3) if current else np.zeros((0, 3))

    def take_finished(self) -> list[Stroke]:
        """The strokes finished since the last call (the capture thread hands them over)."""
        new = self.capture.strokes[self.taken :]
        self.taken += len(new)
        return new

    def commit(self, stroke: Stroke) -> NodeRef:
        """One stroke as one undoable new skeleton of the prim (on the thread that edits)."""
        return self.session.new_skeleton(stroke.points, stroke.radius, prim_path=self.prim_path)

    def run(self, max_frames: int | None = None) -> list[NodeRef]:
        """Replay the whole source headless, committing every stroke; return their first nodes."""
        refs, frames = [], 0
        while max_frames is None or frames < max_frames:
            frame = self.next_frame()
            if frame is None:
                break
            self.step(frame)
            frames += 1
            refs += [self.commit(s) for s in self.take_finished()]
        self.capture.end()
        refs += [self.commit(s) for s in self.take_finished()]
        return refs

    def close(self) -> None:
        for reader in self.readers:
            reader.stop()
        self.source.close()
