"""The ``celhair edit`` window: a live cel-look viewport over a :class:`Session`.

The widgets only draw and forward input; every edit is a Session call, recorded
on a ``QUndoStack`` (one command per Session step). The picture is celhair's
renderer in a worker thread (``render_worker.py``): a coarse pass at 1/4
resolution right after a change, then the refined pass, at once when nothing is
being dragged, else once the drag ends (or the cursor has rested for
``REFINE_AFTER_MS``); a change cancels the render in flight. Changes coming one
after another (the one before still unrefined: keys held, the wheel, a script)
refine only once ``REFINE_AFTER_MS`` pass with none after the coarse frame, so
each coarse pass starts at once rather than behind a refined one. Where the last
refined frame predicts the next one cheap (``DIRECT_REFINE_SECONDS``), a change
that does not stream renders its refined frame alone, with no coarse pass. A QPainter
overlay draws each skeleton through its spline, the nodes as circles of their
blobby radius, the selection highlighted.

Mouse and keys (Blender's middle-mouse navigation):

==========================  ===============================================
middle drag                 orbit around the head (leaves the shot camera)
Shift + middle drag         pan
wheel                       zoom
left click / Shift+click    select a node / add or remove it
left drag on empty space    box select (Shift adds)
left drag on a node         move the selection in the view plane;
                            hold X, Y or Z while dragging to move along that axis
Ctrl + wheel                scale the selected nodes' radius (x1.1 a step)
Ctrl + left drag            scale the selected nodes' weight: up x2 per 100 pixels,
                            down /2 (Ctrl+click on a node selects it first)
A / Shift+A                 select the whole skeletons / prims of the selected nodes
I                           insert a node after the selected one (at a tip: extend)
Delete / Backspace          delete the selected nodes
Shift+D                     duplicate the selected skeletons
M                           mirror the selected skeletons across the head
N                           draw a skeleton: click points (on the hair or head surface
                            under the cursor, else on the plane through the head facing
                            the view), Enter ends it, Esc cancels
F                           frame the selection (or the whole hair)
C                           view through the shot camera / the orbit camera
O / H                       toggle the overlay / the hair
T                           show the fingertip dock (a depth source draws strokes;
                            hold Space to draw one with a live source or a replay
                            without recorded triggers)
Ctrl+Z / Ctrl+Shift+Z       undo / redo
Ctrl+S                      save the edit layer
==========================  ===============================================
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np
import shiboken6
from PySide6.QtCore import QPointF, QProcess, QRectF, Qt, QTimer, Signal
from PySide6.QtGui import (
    QAction,
    QColor,
    QImage,
    QKeySequence,
    QPainter,
    QPen,
    QPolygonF,
    QUndoCommand,
    QUndoStack,
)
from PySide6.QtWidgets import (
    QApplication,
    QCheckBox,
    QColorDialog,
    QDockWidget,
    QDoubleSpinBox,
    QFormLayout,
    QLabel,
    QMainWindow,
    QMessageBox,
    QPushButton,
    QSlider,
    QToolBar,
    QVBoxLayout,
    QWidget,
)

from celhair.editor.fingertip_dock import FingertipDock
from celhair.editor.gc_pacing import CollectorPacing
from celhair.editor.node_refs import NodeRefs
from celhair.editor.orbit_camera import OrbitCamera
from celhair.editor.render_worker import RenderJob, RenderResult, RenderWorker, StageClock, coarse_scene
from celhair.editor.session import Session
from celhair.errors import CelHairError
from celhair.render.camera import PinholeCamera
from celhair.render.renderer import RenderOptions
from celhair.render.scene import RenderScene, read_scene

REFINE_AFTER_MS = 120
# A change goes straight to the refined pass, with no coarse pass before it, when the
# last refined frame's cost per pixel (march, finishing, display) predicts the new one
# within this: a coarse frame would only delay it (the side tail at 960x540, ~0.15 s).
# Heavier stages (the full head, ~0.6 s) and changes coming one after another keep the
# coarse pass first.
DIRECT_REFINE_SECONDS = 0.25
PICK_PIXELS = 7.0
DRAG_START_PIXELS = 3.0
SPLINE_SAMPLES = 6  # overlay points per span of each skeleton's spline
DENSE_NODES = 4000  # above this many nodes the overlay draws node polylines, circles only when selected
WHEEL_RADIUS_FACTOR = 1.1
WEIGHT_DRAG_PIXELS = 100.0  # a Ctrl + drag this far up doubles the selected weights
BACKGROUND = QColor(58, 60, 66)
SELECTED = QColor(255, 170, 40)
NODE = QColor(120, 200, 255, 70)
CURVE = QColor(255, 255, 255, 150)


def view_depth(camera: PinholeCamera, points: np.ndarray) -> np.ndarray:
    return -((np.asarray(points, float).reshape(-1, 3) - camera.origin) @ camera.back)


@dataclasses.dataclass
class OverlayNodes:
    """Every node as the overlay draws and picks it."""

    refs: NodeRefs
    world: np.ndarray  # (N, 3)
    pixels: np.ndarray  # (N, 2)
    radius_px: np.ndarray  # (N,)
    depth: np.ndarray  # (N,)
    polylines: list[QPolygonF]  # the skeletons' splines in pixels, ready to paint
    dense: bool = False  # too many nodes to draw each circle: dots, circles for the selection only
    segments: QPolygonF | None = None  # dense: every curve's segments as point pairs, one drawLines


def display_image(rgba: np.ndarray, size: tuple[int, int] | None = None) -> QImage:
    """A frame (H, W, 4 display-encoded uint8, straight alpha) over the viewport's
    background at ``size`` (a coarse pass scaled up smoothly), opaque: the viewport
    paints it 1:1, with no scaling or blending per paint. The render thread makes it
    (QImage and QPainter on an image are safe off the UI thread)."""
    h, w = rgba.shape[:2]
    width, height = size or (w, h)
    rgba = np.ascontiguousarray(rgba)
    source = QImage(rgba.data, w, h, 4 * w, QImage.Format_RGBA8888)
    image = QImage(width, height, QImage.Format_RGB32)
    image.fill(BACKGROUND)
    painter = QPainter(image)
    painter.setRenderHint(QPainter.SmoothPixmapTransform, (w, h) != (width, height))
    painter.drawImage(QRectF(0, 0, width, height), source)
    painter.end()
    return image


def _qpolygon(points: np.ndarray) -> QPolygonF:
    """A QPolygonF of ``points`` (N, 2), filled through a numpy view of its storage
    (no Python per point)."""
    polygon = QPolygonF()
    polygon.resize(len(points))
    storage = shiboken6.VoidPtr(polygon.data(), 16 * len(points), True)
    np.frombuffer(storage, np.float64).reshape(-1, 2)[:] = points
    return polygon


def _polylines(pixels: np.ndarray, counts: np.ndarray) -> list[QPolygonF]:
    """One QPolygonF per polyline of ``counts`` consecutive points of ``pixels`` (N, 2),
    built once per camera change, not per paint."""
    ends = np.cumsum(counts)
    return [
        _qpolygon(pixels[start:end])
        for start, end in zip(ends - counts, ends, strict=True)
        if end - start >= 2
    ]


def _segment_ends(counts: np.ndarray) -> np.ndarray:
    """For polylines of ``counts`` consecutive points, the indices of every segment's two
    points in turn (2 S,): the points gathered by them are the pairs of one ``drawLines``
    call, a dense groom's thousands of curves without a Python step (or a QPolygonF) each."""
    last = np.zeros(int(counts.sum()), bool)
    last[np.cumsum(counts)[counts > 0] - 1] = True  # a polyline's last point starts no segment
    start = np.flatnonzero(~last)
    return np.stack([start, start + 1], axis=1).reshape(-1)


class SessionCommand(QUndoCommand):
    """One Session step on the QUndoStack; it is already applied when pushed."""

    def __init__(self, window: EditorWindow, label: str) -> None:
        super().__init__(label)
        self._window = window
        self._applied = True

    def redo(self) -> None:
        if self._applied:  # the edit happened before the push
            self._applied = False
            return
        self._window.session.redo()
        self._window.changed()

    def undo(self) -> None:
        self._window.session.undo()
        self._window.changed()


class Viewport(QWidget):
    """Draws the latest render and the overlay; forwards input to the window."""

    def __init__(self, window: EditorWindow) -> None:
        super().__init__()
        self.window_ = window
        self.setMouseTracking(False)
        self.setFocusPolicy(Qt.StrongFocus)
        self.setMinimumSize(160, 90)
        self._overlay: tuple[tuple, QImage] | None = None  # the overlay drawn once, by what it shows

    def paintEvent(self, _event) -> None:
        w = self.window_
        painter = QPainter(self)
        if w.image is not None and w.image.size() == self.size():
            painter.setRenderHint(QPainter.SmoothPixmapTransform, self.devicePixelRatioF() != 1.0)
            painter.drawImage(0, 0, w.image)  # opaque, the viewport's size: a copy
        else:  # none yet, or made for the size before a resize
            painter.fillRect(self.rect(), BACKGROUND)
            if w.image is not None:
                painter.setRenderHint(QPainter.SmoothPixmapTransform, True)
                painter.drawImage(QRectF(0, 0, self.width(), self.height()), w.image)
        painter.setRenderHint(QPainter.Antialiasing, True)
        if w.show_overlay and w.nodes is not None and w.view_frame is None:
            painter.drawImage(0, 0, self._overlay_image(w.nodes, tuple(w.session.selection)))
        if w.box is not None:
            painter.setPen(QPen(SELECTED, 1, Qt.DashLine))
            painter.drawRect(QRectF(w.box[0], w.box[1]).normalized())
        live = w.fingertips.live_stroke
        if len(live) >= 1:
            painter.setPen(QPen(SELECTED, 2))
            pixels = w.camera().project(live, self.width(), self.height())
            for a, b in zip(pixels, pixels[1:], strict=False):
                painter.drawLine(QPointF(*a), QPointF(*b))
        if w.drawing is not None:
            painter.setPen(QPen(SELECTED, 2))
            pts = [QPointF(*p) for p in w.drawing_pixels()]
            for a, b in zip(pts, pts[1:], strict=False):
                painter.drawLine(a, b)
            for p in pts:
                painter.drawEllipse(p, 4, 4)
        painter.end()
        w.painted()

    def _overlay_image(self, nodes: OverlayNodes, selection: tuple) -> QImage:
        """The overlay on a transparent image, drawn again only when the nodes, the
        selection or the size change: a new frame from the worker (the refined one
        after its coarse one, or after the edit's own paint) is then one image over
        another (~0.5 ms) instead of every curve and circle again (~6 ms on the side
        tail at 960x540)."""
        ratio = self.devicePixelRatioF()
        key = (nodes, selection, self.width(), self.height(), ratio)
        cached = self._overlay
        if cached is not None and cached[0][0] is nodes and cached[0][1:] == key[1:]:
            return cached[1]
        size = (round(self.width() * ratio), round(self.height() * ratio))
        image = QImage(*size, QImage.Format_ARGB32_Premultiplied)
        image.setDevicePixelRatio(ratio)
        image.fill(Qt.transparent)
        painter = QPainter(image)
        self._paint_overlay(painter, nodes, set(selection))
        painter.end()
        self._overlay = (key, image)
        return image

    def _paint_overlay(self, painter: QPainter, nodes: OverlayNodes, selected: set) -> None:
        painter.setRenderHint(QPainter.Antialiasing, not nodes.dense)
        painter.setPen(QPen(CURVE, 0 if nodes.dense else 1.2))  # width 0: Qt's fast cosmetic lines
        if nodes.segments is not None:
            # data(): the pairs' own storage, so Qt reads them all in place (a curve's inner
            # points blend twice where its segments meet, as crossing curves do)
            painter.drawLines(nodes.segments.data(), nodes.segments.size() // 2)
        for polyline in nodes.polylines:
            painter.drawPolyline(polyline)
        painter.setBrush(Qt.NoBrush)
        painter.setPen(QPen(NODE, 1.0))
        if not nodes.dense:
            for ref, (x, y), r, d in zip(nodes.refs, nodes.pixels, nodes.radius_px, nodes.depth, strict=True):
                if d > 0 and ref not in selected:
                    painter.drawEllipse(QPointF(x, y), max(r, 2.0), max(r, 2.0))
        painter.setPen(QPen(SELECTED, 2.0))
        for ref in selected:
            i = nodes.refs.index_of(ref)
            if i is not None and nodes.depth[i] > 0:
                r = max(float(nodes.radius_px[i]), 2.0)
                painter.drawEllipse(QPointF(*nodes.pixels[i]), r, r)

    def mousePressEvent(self, event) -> None:
        self.window_.mouse_press(event)

    def mouseMoveEvent(self, event) -> None:
        self.window_.mouse_move(event)

    def mouseReleaseEvent(self, event) -> None:
        self.window_.mouse_release(event)

    def wheelEvent(self, event) -> None:
        self.window_.wheel(event)

    def keyPressEvent(self, event) -> None:
        if not self.window_.key_press(event):
            super().keyPressEvent(event)

    def keyReleaseEvent(self, event) -> None:
        self.window_.key_release(event)

    def resizeEvent(self, _event) -> None:
        self.window_.changed(camera_only=True)


class EditorWindow(QMainWindow):
    """The editor window on one Session (see the module docstring)."""

    rendered = Signal(object)
    render_failed = Signal(str)

    def __init__(
        self, session: Session, *, size: tuple[int, int] | None = None, screenshot: Path | None = None
    ):
        super().__init__()
        self.session = session
        self.screenshot = screenshot
        self.ask_on_close = screenshot is None  # scripts and tests close without the question
        self.undo_stack = QUndoStack(self)
        self.show_overlay = True
        self.show_hair = True
        self.show_outlines = True
        self.use_shot_camera = True
        self.image: QImage | None = None
        self.nodes: OverlayNodes | None = None
        self.box: tuple[QPointF, QPointF] | None = None
        self.drawing: list[np.ndarray] | None = None
        self.last_refined: RenderResult | None = None
        self.last_error: str | None = None
        self.render_seconds: dict[str, float] = {}
        self.generation = 0
        self._refined_generation = -1
        self._refine_submitted = -1
        self._coarse_shown = -1
        self._rest_generation = -1
        self._screenshot_taken = False
        self._drag: dict | None = None
        self._weight_drag: dict | None = None  # a Ctrl + drag scaling the selected weights
        self._space_held = False  # the space bar is down and drawing a fingertip stroke
        self._nav: tuple[str, QPointF] | None = None
        self._axis_lock: int | None = None
        self.simulation_layers = session.show_rest_pose()
        self.view_frame: float | None = None  # None: the rest pose, which edits change
        self.resim: QProcess | None = None
        self.resim_output: Path | None = None
        self._scene_cache: tuple[int, RenderScene] | None = None
        self._base_scene: tuple[tuple, RenderScene] | None = None
        self._overlay_world: tuple[int, dict] | None = None
        self._content_generation = 0
        self._surface_cache: dict = {}  # the meshes' world geometry by content, between stage reads
        self._streaming = False  # the last change came before the one before it was refined
        self._edit_clock: StageClock | None = None  # started by an edit, handed to its render
        self.shown_stages: dict[str, dict[str, float]] = {}  # per pass, the stages of the last frame shown
        self.shown_generation: dict[str, int] = {}  # per pass, the generation of the last frame shown
        self._unpainted: RenderResult | None = None  # a frame in, not yet on screen
        self.direct_refine_seconds = DIRECT_REFINE_SECONDS
        self._refined_seconds_per_pixel: float | None = None  # of the last refined frame

        self.setWindowTitle(f"celhair edit: {session.path.name} -> {session.edit_layer.name}")
        self.viewport = Viewport(self)
        self.setCentralWidget(self.viewport)
        self._build_panel()
        self.fingertips = FingertipDock(self)
        self.addDockWidget(Qt.RightDockWidgetArea, self.fingertips)
        self.fingertips.hide()
        self._build_actions()
        self._build_timeline()
        self.status = QLabel()
        self.statusBar().addWidget(self.status, 1)

        first = session.read_skeletons()
        scene = read_scene(session.stage, self._time(), file=str(session.path))
        center, radius = self._bounds(first)
        self.orbit = OrbitCamera.from_pinhole(scene.camera, center, up_axis=self._up_axis())
        self.shot_size = (scene.width, scene.height)
        width, height = size or (scene.width, scene.height)
        self.viewport.resize(width, height)
        self.viewport.setMinimumSize(width, height)
        self.viewport.setMaximumSize(width, height)

        self._refine_timer = QTimer(self)
        self._refine_timer.setSingleShot(True)
        self._refine_timer.timeout.connect(self._rested)
        self.rendered.connect(self._on_rendered, Qt.QueuedConnection)
        self.render_failed.connect(self._on_render_failed, Qt.QueuedConnection)
        self.gc_pacing = CollectorPacing(self)  # full collections in the user's pauses
        self.worker = RenderWorker(self._deliver, lambda job, exc: self.render_failed.emit(str(exc)))
        self.changed()

    # ---- set-up -----------------------------------------------------------------

    def _time(self) -> float:
        if self.view_frame is not None:
            return self.view_frame
        t = self.session.time
        return 1.0 if t.IsDefault() else float(t.GetValue())

    def _up_axis(self) -> str:
        from pxr import UsdGeom

        return "Y" if UsdGeom.GetStageUpAxis(self.session.stage) == UsdGeom.Tokens.y else "Z"

    @staticmethod
    def _bounds(skeletons) -> tuple[np.ndarray, float]:
        pts = np.concatenate([sk.world_points() for sk in skeletons]) if skeletons else np.zeros((1, 3))
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        return 0.5 * (lo + hi), float(0.5 * np.linalg.norm(hi - lo)) + 1e-3

    def _build_panel(self) -> None:
        dock = QDockWidget("Groom", self)
        dock.setFeatures(QDockWidget.NoDockWidgetFeatures)
        panel = QWidget()
        form = QFormLayout()
        self._spin: dict[str, QDoubleSpinBox] = {}

        def spin(name: str, lo: float, hi: float, step: float, apply) -> QDoubleSpinBox:
            box = QDoubleSpinBox()
            box.setDecimals(4)
            box.setRange(lo, hi)
            box.setSingleStep(step)
            box.setKeyboardTracking(False)
            box.valueChanged.connect(lambda v, apply=apply: self._panel_edit(apply, v))
            form.addRow(name, box)
            self._spin[name] = box
            return box

        spin("threshold", 0.001, 100.0, 0.01, lambda v: self.session.set_threshold(v))
        spin("radius", 0.0001, 10.0, 0.001, lambda v: self.session.set_radius(v))
        spin("weight", -10.0, 10.0, 0.05, lambda v: self.session.set_weight(v))
        for name in ("t_specular", "t_diffuse"):
            spin(name, 0.0, 1.0, 0.01, lambda v, name=name: self.session.set_material_input(name, v))
        self._colour_buttons: dict[str, QPushButton] = {}
        for name in ("c_specular", "c_diffuse", "c_shade"):
            button = QPushButton()
            button.clicked.connect(lambda _=False, name=name: self._pick_colour(name))
            form.addRow(name, button)
            self._colour_buttons[name] = button
        self._outline_box = QCheckBox("outline")
        self._outline_box.toggled.connect(
            lambda v: self._panel_edit(lambda v: self.session.set_material_input("outline", v), v)
        )
        form.addRow(self._outline_box)
        self._toggles: dict[str, QCheckBox] = {}
        for name, label in (
            ("show_overlay", "overlay"),
            ("show_hair", "hair"),
            ("show_outlines", "outlines (viewport)"),
            ("use_shot_camera", "shot camera"),
        ):
            box = QCheckBox(label)
            box.setChecked(getattr(self, name))
            box.toggled.connect(lambda v, name=name: self._toggle(name, v))
            form.addRow(box)
            self._toggles[name] = box
        layout = QVBoxLayout(panel)
        layout.addLayout(form)
        layout.addStretch(1)
        dock.setWidget(panel)
        self.addDockWidget(Qt.RightDockWidgetArea, dock)
        self._updating_panel = False

    def _build_actions(self) -> None:
        def action(text: str, shortcut, slot) -> QAction:
            act = QAction(text, self)
            act.setShortcut(QKeySequence(shortcut))
            act.setShortcutContext(Qt.WindowShortcut)
            act.triggered.connect(slot)
            self.addAction(act)
            return act

        undo = self.undo_stack.createUndoAction(self, "Undo")
        undo.setShortcut(QKeySequence.Undo)
        redo = self.undo_stack.createRedoAction(self, "Redo")
        redo.setShortcuts([QKeySequence("Ctrl+Shift+Z"), QKeySequence("Ctrl+Y")])
        self.addActions([undo, redo])
        action("Save", QKeySequence.Save, self.save)
        menu = self.menuBar().addMenu("&Edit")
        menu.addActions([undo, redo])

    def _build_timeline(self) -> None:
        """Frames of the shot: scrub or play what the stage holds (its sim layers too);
        the rest pose button goes back to what edits change."""
        stage = self.session.stage
        if stage.HasAuthoredTimeCodeRange():
            self.frames = (int(stage.GetStartTimeCode()), int(stage.GetEndTimeCode()))
        else:
            self.frames = self.session.simulated_frames() or (1, 1)
        bar = QToolBar("Timeline", self)
        bar.setMovable(False)
        self.rest_button = QPushButton("rest pose")
        self.rest_button.setCheckable(True)
        self.rest_button.setChecked(True)
        self.rest_button.toggled.connect(
            lambda on: self.show_frame(None) if on else self.show_frame(self.slider.value())
        )
        self.play_button = QPushButton("play")
        self.play_button.setCheckable(True)
        self.play_button.toggled.connect(self._play)
        self.slider = QSlider(Qt.Horizontal)
        self.slider.setRange(*self.frames)
        self.slider.valueChanged.connect(lambda f: self.show_frame(float(f)))
        self.frame_label = QLabel()
        self.resim_button = QPushButton("re-simulate")
        self.resim_button.setEnabled(False)
        self.resim_button.clicked.connect(self.resimulate)
        for widget in (self.rest_button, self.play_button, self.slider, self.frame_label, self.resim_button):
            bar.addWidget(widget)
        self.addToolBar(Qt.BottomToolBarArea, bar)
        self._play_timer = QTimer(self)
        self._play_timer.timeout.connect(self._next_frame)
        self._show_frame_label()

    def _show_frame_label(self) -> None:
        self.frame_label.setText("rest pose" if self.view_frame is None else f"frame {self.view_frame:g}")

    def show_frame(self, frame: float | None) -> None:
        """Show the stage at ``frame`` with its simulation, or the rest pose (None)."""
        if frame == self.view_frame:
            return
        stage = self.session.stage
        for path in self.simulation_layers:
            layer_id = next(
                (layer.identifier for layer in stage.GetLayerStack(False) if layer.realPath == path), path
            )
            (stage.MuteLayer if frame is None else stage.UnmuteLayer)(layer_id)
        self.view_frame = frame
        self.rest_button.blockSignals(True)
        self.rest_button.setChecked(frame is None)
        self.rest_button.blockSignals(False)
        self._show_frame_label()
        self.changed(camera_only=True)

    def _play(self, on: bool) -> None:
        if on:
            fps = self.session.stage.GetFramesPerSecond() or 24.0
            self._play_timer.start(int(1000 / fps))
        else:
            self._play_timer.stop()

    def _next_frame(self) -> None:
        first, last = self.frames
        value = self.slider.value() + 1
        self.slider.setValue(first if value > last else value)

    def resimulate(self) -> None:
        """Save the edits, then run ``celhair sim`` on the shot in its own process (the UI
        stays live; its progress shows in the status bar) into a new sim layer."""
        if self.resim is not None or not self.simulation_layers:
            return
        try:
            self.session.save()
        except CelHairError as exc:
            self.report(exc)
            return
        old = Path(self.simulation_layers[0])
        self.resim_output = old.with_name(f"{old.stem}.edited.usdc")
        shot = self.session.sublayering_path()
        self.resim = QProcess(self)
        self.resim.setProcessChannelMode(QProcess.MergedChannels)
        self.resim.readyReadStandardOutput.connect(self._resim_progress)
        self.resim.finished.connect(self._resim_finished)
        first, last = self.session.simulated_frames() or self.frames
        self.resim.start(
            sys.executable,
            ["-m", "celhair", "sim", str(shot), "--frames", f"{first}-{last}", "-o", str(self.resim_output)],
        )
        self.resim_button.setEnabled(False)
        self.resim_message = "re-simulating"
        self._show_status()

    def _resim_progress(self) -> None:
        text = bytes(self.resim.readAllStandardOutput()).decode(errors="replace")
        lines = [line for line in text.replace("\r", "\n").splitlines() if line.strip()]
        if lines:
            self.resim_message = lines[-1].strip()[:80]
            self._show_status()

    def _resim_finished(self, code: int, _status) -> None:
        self.resim = None
        if code == 0:
            self.resim_message = (
                f"wrote {self.resim_output.name} and {self.resim_output.with_suffix('.shot.usda').name}"
            )
        else:
            self.report(CelHairError(f"celhair sim failed: {self.resim_message}", file=self.resim_output))
            self.resim_message = ""
        self._show_status()

    # ---- state changes ----------------------------------------------------------

    def changed(self, *, camera_only: bool = False, panel: bool = True) -> None:
        """Something the picture depends on changed: new overlay, coarse pass now,
        refined pass when idle (the render in flight is cancelled). ``panel`` False: the
        panel shows nothing that changed, or the caller synced it (a drag's steps)."""
        if not hasattr(self, "worker"):
            return
        clock, self._edit_clock = self._edit_clock or StageClock(), None
        self.gc_pacing.activity()
        if not camera_only:
            self._content_generation += 1
            if panel:
                self._sync_panel()
            clock.mark("panel")
        # The change before this one was not refined yet: changes are streaming in.
        self._streaming = self.generation > 0 and self._refined_generation != self.generation
        self.generation += 1
        self._scene_cache = None
        self.last_refined = None
        try:
            scene = self._scene()
            kind = "refined" if self._refine_directly(scene) else "coarse"
            if kind == "refined":
                self._refine_submitted = self.generation
            else:
                scene = coarse_scene(scene)
            clock.mark("scene")
            job = RenderJob(
                self.generation, kind, scene, self._options(), clock=clock, display_size=self._size()
            )
            self.worker.submit(job)
            self._update_overlay()  # while the worker renders
        except CelHairError as exc:
            self.report(exc)
        self._refine_timer.start(REFINE_AFTER_MS)
        self._show_status()
        self.viewport.update()

    def _refine_directly(self, scene: RenderScene) -> bool:
        """Whether this change skips the coarse pass: not streaming, and the refined
        frame predicted within ``direct_refine_seconds`` by the last one's cost per pixel."""
        if self._streaming or self._refined_seconds_per_pixel is None:
            return False
        predicted = self._refined_seconds_per_pixel * scene.width * scene.height
        return predicted <= self.direct_refine_seconds

    def _size(self) -> tuple[int, int]:
        return self.viewport.width(), self.viewport.height()

    def _options(self) -> RenderOptions:
        # The viewport shows no Cryptomatte: its march writes no id coverage for it.
        return RenderOptions(outlines=self.show_outlines, cryptomatte=False)

    def camera(self) -> PinholeCamera:
        """The camera the viewport shows at its current size."""
        return self._scene().camera

    def _scene(self) -> RenderScene:
        """The scene to render: the stage read once per content change (and size, frame,
        hair toggle), with the orbit camera swapped in per camera move."""
        if self._scene_cache is not None and self._scene_cache[0] == self.generation:
            return self._scene_cache[1]
        w, h = self.viewport.width(), self.viewport.height()
        key = (self._content_generation, w, h, self.view_frame, self.show_hair)
        if self._base_scene is None or self._base_scene[0] != key:
            scene = read_scene(
                self.session.stage,
                self._time(),
                file=str(self.session.path),
                resolution=(w, h),
                surface_cache=self._surface_cache,
            )
            if not self.show_hair:
                scene = dataclasses.replace(scene, hair=[])
            self._base_scene = (key, scene)
        scene = self._base_scene[1]
        if not self.use_shot_camera:
            scene = dataclasses.replace(scene, camera=self.orbit.pinhole(w, h))
        self._scene_cache = (self.generation, scene)
        return scene

    def _interacting(self) -> bool:
        return self._drag is not None or self._nav is not None or self._weight_drag is not None

    def _rested(self) -> None:
        """Nothing changed for REFINE_AFTER_MS, even mid-drag: refine."""
        self._rest_generation = self.generation
        self._submit_refined()

    def _submit_refined(self, coarse: RenderResult | None = None) -> None:
        if self._interacting() and self._rest_generation != self.generation:
            return
        if self._refine_submitted == self.generation or self._coarse_shown != self.generation:
            return  # refined already asked for, or the coarse pass (which asks) is still out
        self._refine_submitted = self.generation
        self._refine_timer.stop()
        # Straight after its coarse frame, the refined one's stages go on from the coarse one's.
        clock = coarse.job.clock.follow("coarse ") if coarse is not None else StageClock()
        try:
            self.worker.submit(
                RenderJob(
                    self.generation,
                    "refined",
                    self._scene(),
                    self._options(),
                    clock=clock,
                    display_size=self._size(),
                )
            )
        except CelHairError as exc:
            self.report(exc)

    def _deliver(self, result: RenderResult) -> None:
        """On the render thread: the frame as the viewport paints it, then the signal
        that hands it to the UI thread."""
        result.display = display_image(result.rgba, result.job.display_size)
        self.rendered.emit(result)

    def _on_rendered(self, result: RenderResult) -> None:
        if result.job.generation != self.generation:
            return  # a stale frame
        result.job.clock.mark("delivery")  # the worker's signal through the UI thread's queue
        self._unpainted = result
        h, w = result.rgba.shape[:2]
        if result.display is None:  # delivered by other means than the worker
            result.display = display_image(result.rgba, result.job.display_size)
        self.image = result.display
        self.render_seconds[result.job.kind] = result.seconds
        if result.job.kind == "refined":
            self.last_refined = result
            self._refined_generation = result.job.generation
            if result.marched_share == 1.0:  # a re-render's cost says nothing of a whole frame's
                self._refined_seconds_per_pixel = result.image_seconds / (w * h)
        else:
            self._coarse_shown = result.job.generation
            if self._streaming:  # refine once no change follows for a while
                self._refine_timer.start(REFINE_AFTER_MS)
            else:
                self._submit_refined(result)  # at once unless a drag goes on
        self._show_status()
        self.viewport.update()

    def _on_render_failed(self, message: str) -> None:
        self.report(CelHairError(message))

    def painted(self) -> None:
        """After a paint: note the stages of the frame it showed; take the screenshot
        once the refined frame is on screen."""
        if self._unpainted is not None:
            shown, self._unpainted = self._unpainted, None
            shown.job.clock.mark("paint")
            self.shown_stages[shown.job.kind] = dict(shown.job.clock.seconds)
            self.shown_generation[shown.job.kind] = shown.job.generation
        if (
            self.screenshot is not None
            and not self._screenshot_taken
            and self.last_refined is not None
            and self._refined_generation == self.generation
        ):
            self._screenshot_taken = True
            QTimer.singleShot(0, self._take_screenshot)

    def _take_screenshot(self) -> None:
        from celhair.fileio import atomic_output

        with atomic_output(self.screenshot) as temp:
            if not self.grab().save(str(temp), "PNG"):
                raise CelHairError("could not write the screenshot", file=self.screenshot)
        self.close()

    def refined_ready(self) -> bool:
        return self.last_refined is not None and self._refined_generation == self.generation

    def _show_status(self) -> None:
        parts = [f"{len(self.session.selection)} node(s) selected"]
        parts += [f"{kind} {1000 * s:.0f} ms" for kind, s in sorted(self.render_seconds.items())]
        if self.session.edited:  # not dirty: that exports the layer, after every change
            parts.append("unsaved edits")
        stale = bool(self.simulation_layers and self.session.undo_labels)
        if stale:
            names = ", ".join(Path(p).name for p in self.simulation_layers)
            parts.append(f"{names} is stale after these edits: re-simulate")
        if hasattr(self, "resim_button"):
            self.resim_button.setEnabled(stale and self.resim is None)
        if getattr(self, "resim_message", ""):
            parts.append(self.resim_message)
        self.status.setText("  |  ".join(parts))

    def report(self, error: Exception) -> None:
        """Show a bad request in a dialog (non-blocking); nothing is lost."""
        self.last_error = str(error)
        box = QMessageBox(QMessageBox.Warning, "celhair edit", str(error), QMessageBox.Ok, self)
        box.setAttribute(Qt.WA_DeleteOnClose)
        box.open()

    def _sync_panel(self) -> None:
        """Show the selection's and the material's current values in the panel."""
        self._updating_panel = True
        try:
            paths = self.session.skeleton_paths()
            first = self.session.skeletons(paths[0]) if paths else None
            if first is not None:
                self._spin["threshold"].setValue(first.threshold)
            for name in ("radius", "weight"):
                self._spin[name].setEnabled(bool(self.session.selection))
            if self.session.selection:
                ref = self.session.selection[0]
                sk = first if first is not None and first.path == ref[0] else self.session.skeletons(ref[0])
                index = sk.offsets[ref[1]] + ref[2]
                self._spin["radius"].setValue(float(sk.radius[index]))
                self._spin["weight"].setValue(float(sk.weight[index]))
            try:
                values = self.session.material_inputs()
            except CelHairError:
                values = {}
            for name in ("t_specular", "t_diffuse"):
                if name in values:
                    self._spin[name].setValue(float(values[name]))
            for name, button in self._colour_buttons.items():
                if name in values:
                    r, g, b = (int(round(255 * min(max(v, 0.0), 1.0))) for v in values[name])
                    style = f"background-color: rgb({r}, {g}, {b});"
                    if button.styleSheet() != style:  # setting one re-polishes the button
                        button.setStyleSheet(style)
            if "outline" in values:
                self._outline_box.setChecked(bool(values["outline"]))
        finally:
            self._updating_panel = False

    def _panel_edit(self, apply, value) -> None:
        if self._updating_panel:
            return
        self.edit("panel", lambda: apply(value))

    def _pick_colour(self, name: str) -> None:
        current = self.session.material_inputs()[name]
        colour = QColorDialog.getColor(QColor.fromRgbF(*current), self, name)
        if colour.isValid():
            self.edit(name, lambda: self.session.set_material_input(name, colour.getRgbF()[:3]))

    def _toggle(self, name: str, value: bool) -> None:
        setattr(self, name, value)
        self.changed(camera_only=name == "use_shot_camera")

    def edit(self, label: str, apply) -> bool:
        """Run a Session edit; push it on the undo stack when it made a step."""
        self.show_frame(None)  # edits change the rest pose: show it
        before = len(self.session.undo_labels)
        clock = StageClock()
        try:
            apply()
        except CelHairError as exc:
            self.report(exc)
            return False
        if len(self.session.undo_labels) > before:
            self.undo_stack.push(SessionCommand(self, self.session.undo_labels[-1]))
        clock.mark("edit")
        self._edit_clock = clock
        self.changed()
        return True

    def save(self) -> None:
        try:
            self.session.save()
        except CelHairError as exc:
            self.report(exc)
        self._show_status()

    # ---- overlay and picking ----------------------------------------------------

    def _overlay_geometry(self) -> dict:
        """World-space nodes and spline polylines, read once per content change."""
        if self._overlay_world is not None and self._overlay_world[0] == self._content_generation:
            return self._overlay_world[1]
        from celhair.procedurals.cook import skeleton_curves

        world, radius, lines, counts = [], [], [], []
        skeletons = self.session.read_skeletons()
        dense = sum(sk.node_count for sk in skeletons) > DENSE_NODES
        samples = 1 if dense else SPLINE_SAMPLES
        for sk in skeletons:
            wp = sk.world_points()
            world.append(wp)
            radius.append(sk.world_radius())
            frame = None
            if samples > 1:
                try:
                    frame = skeleton_curves(sk, samples=samples)
                except ValueError:  # data the splines cannot take: show its nodes
                    frame = None
            lines.append(wp if frame is None else frame.points)
            counts.append(sk.counts if frame is None else frame.counts)
        world = np.concatenate(world) if world else np.zeros((0, 3))
        counts = np.concatenate(counts).astype(np.int64) if counts else np.zeros(0, np.int64)
        geometry = {
            "refs": NodeRefs([sk.path for sk in skeletons], [sk.counts for sk in skeletons]),
            "world": world,
            "radius": np.concatenate(radius) if radius else np.zeros(0),
            # one spline point a node: the node polylines themselves, projected once
            "lines": world if samples == 1 or not lines else np.concatenate(lines),
            "counts": counts,
            "dense": dense,
            "segment_ends": _segment_ends(counts) if dense else None,
        }
        self._overlay_world = (self._content_generation, geometry)
        return geometry

    def _update_overlay(self) -> None:
        """Project the overlay geometry for the current camera (numpy, one call each)."""
        g = self._overlay_geometry()
        camera = self.camera()
        w, h = self.viewport.width(), self.viewport.height()
        depth = view_depth(camera, g["world"])
        pixels = camera.project(g["world"], w, h) if len(g["world"]) else np.zeros((0, 2))
        if g["lines"] is g["world"]:
            line_pixels = pixels
        else:
            line_pixels = camera.project(g["lines"], w, h) if len(g["lines"]) else np.zeros((0, 2))
        dense = g["dense"]
        self.nodes = OverlayNodes(
            g["refs"],
            g["world"],
            pixels,
            (0.5 * h / camera.tan_y) * g["radius"] / np.maximum(depth, 1e-9),
            depth,
            [] if dense else _polylines(line_pixels, g["counts"]),
            dense=dense,
            segments=_qpolygon(line_pixels[g["segment_ends"]]) if dense else None,
        )

    def pick(self, x: float, y: float) -> int | None:
        """Index into ``nodes`` of the nearest node drawn under (x, y), or None."""
        nodes = self.nodes
        if nodes is None or not len(nodes.refs):
            return None
        d = np.hypot(nodes.pixels[:, 0] - x, nodes.pixels[:, 1] - y)
        reach = np.maximum(nodes.radius_px, PICK_PIXELS)
        d = np.where((d <= reach) & (nodes.depth > 0), d, np.inf)
        best = int(np.argmin(d))
        return best if math.isfinite(d[best]) else None

    # ---- input ------------------------------------------------------------------

    def mouse_press(self, event) -> None:
        pos = event.position()
        shift = bool(event.modifiers() & Qt.ShiftModifier)
        if event.button() == Qt.MiddleButton:
            self._nav = ("pan" if shift else "orbit", pos)
            if self.use_shot_camera:
                self._toggles["use_shot_camera"].setChecked(False)
            return
        if event.button() != Qt.LeftButton:
            return
        if self.drawing is not None:
            self._add_drawing_point(pos)
            return
        self.show_frame(None)
        hit = self.pick(pos.x(), pos.y())
        if event.modifiers() & Qt.ControlModifier:
            if hit is not None and self.nodes.refs[hit] not in self.session.selection:
                self.session.select(*self.nodes.refs[hit])
            if self.session.selection:
                self._weight_drag = {"press": pos, "factor": 1.0, "started": False}
                self._sync_panel()
                self._show_status()
                self.viewport.update()
            return
        if hit is None:
            self.box = (pos, pos)
            self._box_add = shift
            return
        ref = self.nodes.refs[hit]
        if shift:
            if ref in self.session.selection:
                self.session.selection = [r for r in self.session.selection if r != ref]
            else:
                self.session.select(*ref, add=True)
        elif ref not in self.session.selection:
            self.session.select(*ref)
        self._drag = {"ref": ref, "press": pos, "depth": float(self.nodes.depth[hit]), "started": False}
        self._sync_panel()
        self._show_status()
        self.viewport.update()

    def mouse_move(self, event) -> None:
        pos = event.position()
        if self._nav is not None:
            kind, last = self._nav
            dx, dy = pos.x() - last.x(), pos.y() - last.y()
            if kind == "orbit":
                self.orbit.orbit(dx, dy)
            else:
                self.orbit.pan(dx, dy, self.viewport.height())
            self._nav = (kind, pos)
            self.changed(camera_only=True)
            return
        if self.box is not None:
            self.box = (self.box[0], pos)
            self.viewport.update()
            return
        if self._weight_drag is not None:
            self._drag_weight(pos)
            return
        drag = self._drag
        if drag is None or drag["ref"] not in self.session.selection:
            return
        if not drag["started"]:
            if math.hypot(pos.x() - drag["press"].x(), pos.y() - drag["press"].y()) < DRAG_START_PIXELS:
                return
            drag["started"] = True
            self.session.begin_step("move")
        self._drag_to(pos)

    def _drag_to(self, pos: QPointF) -> None:
        drag = self._drag
        camera = self.camera()
        w, h = self.viewport.width(), self.viewport.height()
        target = camera.unproject(pos.x(), pos.y(), drag["depth"], w, h)
        delta = target - self.session.node_position(drag["ref"])
        if self._axis_lock is not None:
            keep = np.zeros(3)
            keep[self._axis_lock] = delta[self._axis_lock]
            delta = keep
        clock = StageClock()
        try:
            self.session.move(delta)
        except CelHairError as exc:
            self.report(exc)
        clock.mark("edit")
        self._edit_clock = clock
        self.changed(panel=False)  # a move changes no value the panel shows

    def _drag_weight(self, pos: QPointF) -> None:
        """Scale the selected weights by 2 per WEIGHT_DRAG_PIXELS moved up since the press."""
        drag = self._weight_drag
        clock = StageClock()
        factor = 2.0 ** ((drag["press"].y() - pos.y()) / WEIGHT_DRAG_PIXELS)
        if not drag["started"]:
            drag["started"] = True
            self.session.begin_step("weight")
        try:
            self.session.scale_weight(factor / drag["factor"])
        except CelHairError as exc:
            self.report(exc)
            return
        drag["factor"] = factor
        self._sync_panel()
        clock.mark("edit")
        self._edit_clock = clock
        self.changed(panel=False)  # synced just now

    def mouse_release(self, event) -> None:
        pos = event.position()
        if event.button() == Qt.MiddleButton:
            self._nav = None
            return
        weight, self._weight_drag = self._weight_drag, None
        if weight is not None:
            if weight["started"]:
                self._end_drag_step("weight")
            return
        if self.box is not None:
            rect = QRectF(self.box[0], pos).normalized()
            self.box = None
            if self.nodes is not None:
                x, y = self.nodes.pixels.T if len(self.nodes.pixels) else (np.zeros(0), np.zeros(0))
                inside = (self.nodes.depth > 0) & (x >= rect.left()) & (x <= rect.right())
                inside &= (y >= rect.top()) & (y <= rect.bottom())
                self.session.select_many(self.nodes.refs.where(inside), add=self._box_add)
            self._sync_panel()
            self._show_status()
            self.viewport.update()
            return
        drag, self._drag = self._drag, None
        if drag is not None and drag["started"]:
            self._end_drag_step("move")

    def _end_drag_step(self, label: str) -> None:
        """A drag's edits as one undoable step (none if they changed nothing)."""
        before = len(self.session.undo_labels)
        self.session.end_step()
        if len(self.session.undo_labels) > before:
            self.undo_stack.push(SessionCommand(self, label))
        self.changed()

    def wheel(self, event) -> None:
        steps = event.angleDelta().y() / 120.0
        if not steps:
            return
        if event.modifiers() & Qt.ControlModifier:
            self.edit("radius", lambda: self.session.scale_radius(WHEEL_RADIUS_FACTOR**steps))
            return
        if self.use_shot_camera:
            self._toggles["use_shot_camera"].setChecked(False)
        self.orbit.zoom(steps)
        self.changed(camera_only=True)

    def key_press(self, event) -> bool:
        key, mods = event.key(), event.modifiers()
        axis = {Qt.Key_X: 0, Qt.Key_Y: 1, Qt.Key_Z: 2}.get(key)
        if axis is not None and self._drag is not None and not mods & Qt.ControlModifier:
            self._axis_lock = axis
            return True
        if mods & Qt.ControlModifier:
            return False
        if self.drawing is not None:
            if key in (Qt.Key_Return, Qt.Key_Enter):
                self._finish_drawing()
            elif key == Qt.Key_Escape:
                self.drawing = None
                self.viewport.update()
            return True
        if key == Qt.Key_Space:
            if event.isAutoRepeat() or self._space_held:
                return self._space_held
            self._space_held = self.fingertips.toggle_drawing()
            return self._space_held
        if key == Qt.Key_T:
            self.fingertips.setVisible(not self.fingertips.isVisible())
        elif key == Qt.Key_F:
            self.frame_selection()
        elif key in (Qt.Key_Delete, Qt.Key_Backspace):
            self.edit("delete", self.session.delete_selected)
        elif key == Qt.Key_I:
            self.edit("insert node", lambda: self.session.insert_node())
        elif key == Qt.Key_D and mods & Qt.ShiftModifier:
            self.edit("duplicate", lambda: self.session.duplicate_selected())
        elif key == Qt.Key_M:
            self.edit("mirror", self.session.mirror_selected)
        elif key == Qt.Key_A:
            whole_prims = bool(mods & Qt.ShiftModifier)
            for prim, curve in {(p, None if whole_prims else c) for p, c, _ in self.session.selection}:
                self.session.select(prim, curve, add=True)
            self._sync_panel()
            self._show_status()
            self.viewport.update()
        elif key == Qt.Key_N:
            self.drawing = []
            self.viewport.update()
        elif key == Qt.Key_C:
            self._toggles["use_shot_camera"].setChecked(not self.use_shot_camera)
        elif key == Qt.Key_O:
            self._toggles["show_overlay"].setChecked(not self.show_overlay)
        elif key == Qt.Key_H:
            self._toggles["show_hair"].setChecked(not self.show_hair)
        else:
            return False
        return True

    def key_release(self, event) -> None:
        if event.key() in (Qt.Key_X, Qt.Key_Y, Qt.Key_Z):
            self._axis_lock = None
        if event.key() == Qt.Key_Space and not event.isAutoRepeat() and self._space_held:
            self._space_held = False
            self.fingertips.toggle_drawing()  # the stroke ends: committed as one undoable edit

    def frame_selection(self) -> None:
        """Aim the orbit camera at the selected nodes (all nodes when none is selected)."""
        if self.session.selection:
            world = np.array([self.session.node_position(r) for r in self.session.selection])
            pad = 0.05
        else:
            world = self.nodes.world if self.nodes is not None else np.zeros((1, 3))
            pad = 0.0
        lo, hi = world.min(axis=0), world.max(axis=0)
        self.orbit.frame(0.5 * (lo + hi), float(0.5 * np.linalg.norm(hi - lo)) + pad * self.orbit.distance)
        if self.use_shot_camera:
            self._toggles["use_shot_camera"].setChecked(False)
        else:
            self.changed(camera_only=True)

    # ---- drawing a new skeleton ---------------------------------------------------

    def surface_point(self, x: float, y: float) -> np.ndarray | None:
        """The world point of the hair or head surface under pixel (x, y), from the
        refined frame's position AOV (None where that pixel shows nothing)."""
        if self.last_refined is None:
            return None
        frame = self.last_refined.frame
        h, w = frame.depth.shape
        px, py = int(x * w / self.viewport.width()), int(y * h / self.viewport.height())
        if (
            not (0 <= px < w and 0 <= py < h)
            or not np.isfinite(frame.depth[py, px])
            or frame.ids[py, px] == 0
        ):
            return None
        return frame.position[py, px].astype(np.float64)

    def _add_drawing_point(self, pos: QPointF) -> None:
        """A point of the new skeleton: on the hair or head surface under the cursor, else
        on the plane through the head facing the view."""
        point = self.surface_point(pos.x(), pos.y())
        if point is None:
            origin, _ = self.session.head_frame()
            depth = float(view_depth(self.camera(), origin)[0])
            w, h = self.viewport.width(), self.viewport.height()
            point = self.camera().unproject(pos.x(), pos.y(), depth, w, h)
        self.drawing.append(point)
        self.viewport.update()

    def drawing_pixels(self) -> np.ndarray:
        if not self.drawing:
            return np.zeros((0, 2))
        return self.camera().project(np.array(self.drawing), self.viewport.width(), self.viewport.height())

    def _finish_drawing(self) -> None:
        points, self.drawing = self.drawing, None
        if points and len(points) >= 2:
            radius = self._spin["radius"].value() if self.session.selection else None
            if not radius:
                sk = self.session.skeletons(self.session.skeleton_paths()[0])
                radius = float(np.median(sk.radius))
            self.edit("new skeleton", lambda: self.session.new_skeleton(points, radius))
        self.viewport.update()

    # ---- closing ----------------------------------------------------------------

    def closeEvent(self, event) -> None:
        if self.ask_on_close and self.session.dirty:
            answer = QMessageBox.question(
                self,
                "celhair edit",
                f"Save the edits to {self.session.edit_layer.name}?",
                QMessageBox.Save | QMessageBox.Discard | QMessageBox.Cancel,
            )
            if answer == QMessageBox.Cancel:
                event.ignore()
                return
            if answer == QMessageBox.Save:
                try:
                    self.session.save()
                except CelHairError as exc:
                    self.report(exc)
                    event.ignore()
                    return
        self.fingertips.stop()
        if self.resim is not None:
            self.resim.kill()
            self.resim.waitForFinished(5000)
        self.worker.stop()
        self.gc_pacing.stop()
        event.accept()


def run_window(
    session: Session,
    *,
    size: tuple[int, int] | None = None,
    screenshot: Path | None = None,
    timeout: float = 300.0,
) -> int:
    """Show the window until it closes; with ``screenshot``, until the refined frame is saved
    (or ``timeout`` seconds pass: then an error)."""
    app = QApplication.instance() or QApplication(["celhair edit"])
    window = EditorWindow(session, size=size, screenshot=screenshot)
    window.show()
    started = time.monotonic()
    if screenshot is not None:
        timer = QTimer()
        timer.timeout.connect(lambda: time.monotonic() - started > timeout and window.close())
        timer.start(500)
    app.exec()
    if screenshot is not None and not window._screenshot_taken:
        raise CelHairError(
            f"the refined viewport did not finish within {timeout:g} s",
            file=session.path,
            fix="try a smaller --size",
        )
    if window.last_error and screenshot is not None:
        raise CelHairError(window.last_error, file=session.path)
    return 0
