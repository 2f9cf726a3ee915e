"""The window's fingertip dock: a depth source's image with the two fingertip regions,
the calibration offset, and strokes that grow live in the viewport.

Frames are read, detected and smoothed on a capture thread (``FingertipDrawing``
touches no USD there); the UI thread gets each frame's preview and any finished
strokes through a queued signal and commits every stroke as one undoable edit.
Replays run at their recorded pace. Holding the space bar draws a stroke with a
live source or a replay without recorded triggers (a ``seq:`` folder); a recorded
pedal or 3D mouse drives its own replay.
"""

from __future__ import annotations

import threading
import time

import numpy as np
from PySide6.QtCore import QObject, Qt, Signal
from PySide6.QtGui import QImage, QPixmap
from PySide6.QtWidgets import (
    QDockWidget,
    QDoubleSpinBox,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from celhair.editor.fingertip_drawing import FingertipDrawing
from celhair.errors import CelHairError
from celhair.tracking.calibration import Calibration
from celhair.tracking.preview import render_preview

PREVIEW_WIDTH = 320
MAX_REPLAY_WAIT = 0.1  # seconds between replayed frames at most


class _Relay(QObject):
    frame = Signal(object, object, object)  # preview (H, W, 3) uint8, live stroke (K, 3), finished strokes
    ended = Signal(str)


class FingertipDock(QDockWidget):
    """Open a source, watch the fingertips, draw strokes into the window's Session."""

    def __init__(self, window) -> None:
        super().__init__("Fingertips", window)
        self.window_ = window
        self.drawing: FingertipDrawing | None = None
        self.live_stroke = np.zeros((0, 3))
        self.strokes_committed = 0
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._relay = _Relay()
        self._relay.frame.connect(self._on_frame, Qt.QueuedConnection)
        self._relay.ended.connect(self._on_ended, Qt.QueuedConnection)
        self._base: Calibration | None = None

        panel = QWidget()
        layout = QVBoxLayout(panel)
        row = QHBoxLayout()
        self.source_edit = QLineEdit("synthetic")
        self.source_edit.setToolTip(
            "seq:DIR, realsense, realsense:FILE.bag, session:FILE, kinect or synthetic"
        )
        self.open_button = QPushButton("Open")
        self.open_button.clicked.connect(self.toggle_source)
        row.addWidget(self.source_edit, 1)
        row.addWidget(self.open_button)
        layout.addLayout(row)
        self.image = QLabel("no source")
        self.image.setAlignment(Qt.AlignCenter)
        self.image.setMinimumSize(PREVIEW_WIDTH, PREVIEW_WIDTH * 3 // 4)
        layout.addWidget(self.image)
        form = QFormLayout()
        self.offset: list[QDoubleSpinBox] = []
        for axis in "xyz":
            box = QDoubleSpinBox()
            box.setRange(-10.0, 10.0)
            box.setDecimals(3)
            box.setSingleStep(0.01)
            box.valueChanged.connect(self._apply_offset)
            form.addRow(f"calibration {axis}", box)
            self.offset.append(box)
        layout.addLayout(form)
        self.status = QLabel("hold the space bar to draw a stroke")
        self.status.setWordWrap(True)
        layout.addWidget(self.status)
        layout.addStretch(1)
        self.setWidget(panel)

    # ---- source -----------------------------------------------------------------

    def toggle_source(self) -> None:
        if self.drawing is not None:
            self.stop()
            return
        try:
            self.open(self.source_edit.text().strip())
        except CelHairError as exc:
            self.window_.report(exc)

    def open(self, spec: str) -> None:
        """Start capturing from ``spec``; a source that cannot be opened raises one CelHairError."""
        self.stop()
        self.drawing = FingertipDrawing(self.window_.session, spec, space_bar=True)
        self._base = self.drawing.capture.calibration
        self._apply_offset()
        self._stop.clear()
        self._thread = threading.Thread(target=self._capture, name="celhair-fingertips", daemon=True)
        self._thread.start()
        self.open_button.setText("Stop")
        self.status.setText(f"{spec}: capturing")

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(10.0)
            self._thread = None
        if self.drawing is not None:
            self.drawing.close()
            self.drawing = None
        self.live_stroke = np.zeros((0, 3))
        self.open_button.setText("Open")

    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _apply_offset(self) -> None:
        if self.drawing is None or self._base is None:
            return
        matrix = self._base.matrix.copy()
        matrix[3, :3] += [box.value() for box in self.offset]
        self.drawing.capture.calibration = Calibration(matrix, self._base.origin)

    def toggle_drawing(self) -> bool:
        """The space bar going down or up; returns whether the source took it."""
        if self.drawing is None or not self.drawing.space_bar:
            return False
        self.drawing.toggle_drawing()
        return True

    # ---- the capture thread -------------------------------------------------------

    def _capture(self) -> None:
        drawing, message = self.drawing, "the source ended"
        last = None
        try:
            while not self._stop.is_set():
                frame = drawing.next_frame()
                if frame is None:
                    drawing.capture.end()
                    self._relay.frame.emit(None, np.zeros((0, 3)), drawing.take_finished())
                    break
                if not drawing.source.live and last is not None:
                    time.sleep(min(max(frame.time - last, 0.0), MAX_REPLAY_WAIT))
                last = frame.time
                detection = drawing.step(frame)
                preview = render_preview(frame, detection, drawing.capture.current_camera_points())
                self._relay.frame.emit(preview, drawing.live_stroke(), drawing.take_finished())
        except (CelHairError, RuntimeError, OSError) as exc:
            message = str(exc)
        self._relay.ended.emit(message)

    # ---- the UI thread ------------------------------------------------------------

    def _on_frame(self, preview, live, finished) -> None:
        if preview is not None:
            h, w = preview.shape[:2]
            self._preview = np.ascontiguousarray(preview)
            image = QImage(self._preview.data, w, h, 3 * w, QImage.Format_RGB888)
            self.image.setPixmap(
                QPixmap.fromImage(image).scaledToWidth(PREVIEW_WIDTH, Qt.SmoothTransformation)
            )
        self.live_stroke = live
        for stroke in finished:
            if self.drawing is not None and self.window_.edit(
                "stroke", lambda s=stroke: self.drawing.commit(s)
            ):
                self.strokes_committed += 1
                self.status.setText(f"stroke {self.strokes_committed}: {len(stroke)} nodes")
        self.window_.viewport.update()

    def _on_ended(self, message: str) -> None:
        self.status.setText(message)
        self.live_stroke = np.zeros((0, 3))
        self.open_button.setText("Open")
