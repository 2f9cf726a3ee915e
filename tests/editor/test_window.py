"""The editor window, driven with real mouse and key events under a real X server
(Xvfb through pytest-xvfb), on real example stages and the real renderer."""

from __future__ import annotations

import os

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

from PySide6.QtCore import QPoint, QPointF, Qt  # noqa: E402
from PySide6.QtGui import QWheelEvent  # noqa: E402
from PySide6.QtWidgets import QApplication  # noqa: E402

from celhair.editor import Session  # noqa: E402
from celhair.editor.window import EditorWindow  # noqa: E402
from celhair.render.image import read_image  # noqa: E402
from tests.conftest import run_celhair_process, run_cli  # noqa: E402

TAIL = "/Character/Head/Hair/SideTail"
SIZE = (320, 180)
WAIT_MS = 120_000


@pytest.fixture
def shot(example_copy):
    folder = example_copy("side-tail")
    groom = (folder / "groom.usda").read_bytes()
    yield folder / "shot.usda"
    assert (folder / "groom.usda").read_bytes() == groom, "the groom changed"


@pytest.fixture
def window(qtbot, shot):
    session = Session(shot)
    win = EditorWindow(session, size=SIZE)
    win.ask_on_close = False
    qtbot.addWidget(win)
    win.show()
    win.activateWindow()
    qtbot.waitActive(win)  # window shortcuts (Ctrl+Z, Ctrl+S) need the active window
    qtbot.waitUntil(win.refined_ready, timeout=WAIT_MS)
    yield win
    win.worker.stop()
    session.close()


def _node_pixel(win: EditorWindow, ref) -> QPoint:
    camera = win.camera()
    x, y = camera.project(win.session.node_position(ref)[None], *SIZE)[0]
    return QPoint(int(round(x)), int(round(y)))


def _clickable(win: EditorWindow, curve: int) -> tuple[str, int, int]:
    """A node of ``curve`` (not its root) that a click on its own pixel picks (the side
    tail's 48 skeletons overlap on screen, so most nodes hide behind others)."""
    for index, ref in enumerate(win.nodes.refs):
        if ref[0] != TAIL or ref[1] < curve or ref[2] == 0:
            continue
        p = _node_pixel(win, ref)
        if 8 < p.x() < SIZE[0] - 40 and 8 < p.y() < SIZE[1] - 20 and win.pick(p.x(), p.y()) == index:
            return ref
    raise AssertionError("no clickable node")


def _edit_layer_points(win: EditorWindow) -> np.ndarray:
    spec = win.session.layer.GetPrimAtPath(TAIL)
    return np.array(spec.attributes["points"].default, dtype=np.float64)


def test_drag_puts_the_node_under_the_cursor_and_undo_restores_the_layer(qtbot, window):
    empty = window.session.layer.ExportToString()
    ref = _clickable(window, 2)
    start = _node_pixel(window, ref)
    camera = window.camera()
    before = window.session.read_skeletons()[0]
    depth = float(-((window.session.node_position(ref) - camera.origin) @ camera.back))
    end = start + QPoint(25, -12)
    viewport = window.viewport
    qtbot.mousePress(viewport, Qt.LeftButton, pos=start)
    assert window.session.selection == [ref]
    qtbot.mouseMove(viewport, pos=start + QPoint(10, -5))
    qtbot.mouseMove(viewport, pos=end)
    qtbot.mouseRelease(viewport, Qt.LeftButton, pos=end)
    assert window.undo_stack.count() == 1

    points = _edit_layer_points(window)
    sk = window.session.skeletons(TAIL)
    index = sk.offsets[ref[1]] + ref[2]
    world = points[index] @ sk.local_to_world[:3, :3] + sk.local_to_world[3, :3]
    # the node sits under the cursor's pixel, at the depth it was grabbed at
    np.testing.assert_allclose(camera.project(world[None], *SIZE)[0], [end.x(), end.y()], atol=1e-3)
    assert float(-((world - camera.origin) @ camera.back)) == pytest.approx(depth, rel=1e-5)
    others = np.delete(np.arange(len(points)), index)
    np.testing.assert_allclose(points[others], before.points[others], atol=1e-7)

    qtbot.keyClick(viewport, Qt.Key_Z, Qt.ControlModifier)
    assert window.session.layer.ExportToString() == empty
    qtbot.keyClick(viewport, Qt.Key_Z, Qt.ControlModifier | Qt.ShiftModifier)
    np.testing.assert_allclose(_edit_layer_points(window)[index], points[index])


def test_a_drag_syncs_the_panel_at_its_press_and_release_not_each_step(qtbot, window):
    """A move changes nothing the panel shows, so the drag's steps skip reading it back;
    the press and the release (the undoable step) still do."""
    ref = _clickable(window, 2)
    start = _node_pixel(window, ref)
    synced = []
    sync = window._sync_panel
    window._sync_panel = lambda: (synced.append(window.generation), sync())
    viewport = window.viewport
    qtbot.mousePress(viewport, Qt.LeftButton, pos=start)
    pressed = len(synced)
    assert pressed >= 1
    generation = window.generation
    for step in range(1, 4):
        qtbot.mouseMove(viewport, pos=start + QPoint(6 * step, -3 * step))
    assert window.generation > generation  # each step changed the picture
    assert len(synced) == pressed  # and left the panel alone
    qtbot.mouseRelease(viewport, Qt.LeftButton, pos=start + QPoint(18, -9))
    assert len(synced) > pressed and window.undo_stack.count() == 1
    sk = window.session.skeletons(ref[0])
    assert window._spin["radius"].value() == pytest.approx(sk.radius[sk.offsets[ref[1]] + ref[2]], abs=1e-4)
    qtbot.waitUntil(window.refined_ready, timeout=WAIT_MS)


def _wheel(widget, pos: QPoint, notches: int, modifiers) -> None:
    event = QWheelEvent(
        QPointF(pos),
        QPointF(widget.mapToGlobal(pos)),
        QPoint(0, 0),
        QPoint(0, 120 * notches),
        Qt.NoButton,
        modifiers,
        Qt.NoScrollPhase,
        False,
    )
    QApplication.sendEvent(widget, event)


def test_edits_in_a_row_start_each_coarse_pass_at_once_and_refine_when_they_stop(qtbot, window):
    """An edit after a refined frame refines at once; edits coming one after another
    (the one before still unrefined) refine only when they stop, so no refined pass
    is started and cancelled between them."""
    window.direct_refine_seconds = 0.0  # every change starts with a coarse pass
    submitted = []
    submit = window.worker.submit
    window.worker.submit = lambda job: (submitted.append((job.generation, job.kind)), submit(job))
    window.session.select(TAIL, 0, 3)

    def edit_until_coarse_shown() -> int:
        window.edit("radius", lambda: window.session.scale_radius(1.02))
        qtbot.waitUntil(lambda: window.shown_generation.get("coarse") == window.generation, timeout=WAIT_MS)
        return window.generation

    first = edit_until_coarse_shown()  # the frame before it was refined: refined at once
    assert (first, "refined") in submitted
    second = edit_until_coarse_shown()  # cancels the first one's refined pass, if still out
    assert submitted[-1] == (second, "coarse")  # its coarse frame is on screen, no refined pass yet
    cancelled = len(window.worker.cancelled_stats)
    third = edit_until_coarse_shown()
    assert len(window.worker.cancelled_stats) == cancelled  # nothing was in flight to cancel
    assert [kind for generation, kind in submitted if generation in (second, third)] == ["coarse", "coarse"]
    qtbot.waitUntil(window.refined_ready, timeout=WAIT_MS)  # they stopped: refined
    assert submitted[-1] == (third, "refined")
    assert window.shown_stages["coarse"]["edit"] >= 0 and "march" in window.shown_stages["coarse"]


def test_a_cheap_refined_frame_skips_the_coarse_pass_and_equals_a_fresh_render(qtbot, window):
    """After a refined frame whose cost per pixel predicts the next within the budget,
    an edit renders its refined frame alone (no coarse pass first), and that frame is
    a from-scratch render of the edited stage; a stage predicted heavy keeps the coarse
    pass, and so do edits that come while the one before is still unrefined."""
    from celhair.render.renderer import RenderOptions, render_frame
    from celhair.render.scene import read_scene

    submitted = []
    submit = window.worker.submit
    window.worker.submit = lambda job: (submitted.append((job.generation, job.kind)), submit(job))
    window.session.select(TAIL, 0, 3)
    predicted = window._refined_seconds_per_pixel * SIZE[0] * SIZE[1]
    assert predicted > 0

    window.direct_refine_seconds = predicted * 2
    window.edit("radius", lambda: window.session.scale_radius(1.05))
    qtbot.waitUntil(window.refined_ready, timeout=WAIT_MS)
    assert [kind for generation, kind in submitted if generation == window.generation] == ["refined"]
    assert window.shown_generation.get("coarse") != window.generation  # no coarse frame was shown
    fresh = render_frame(
        read_scene(window.session.stage, 1.0, file=str(window.session.path), resolution=SIZE),
        RenderOptions(outlines=window.show_outlines),
    )
    shown = window.last_refined.frame
    assert shown.coverage_ids is None and fresh.coverage_ids is not None  # the viewport: no Cryptomatte
    for name in ("beauty", "depth", "ids", "normal", "outline"):
        assert np.array_equal(getattr(shown, name), getattr(fresh, name)), name

    window.direct_refine_seconds = window._refined_seconds_per_pixel * SIZE[0] * SIZE[1] / 2
    window.edit("radius", lambda: window.session.scale_radius(1.05))
    assert submitted[-1] == (window.generation, "coarse")  # predicted over the budget
    window.direct_refine_seconds = float("inf")
    window.edit("radius", lambda: window.session.scale_radius(1.05))  # the one before is unrefined
    assert submitted[-1] == (window.generation, "coarse")
    qtbot.waitUntil(window.refined_ready, timeout=WAIT_MS)


def test_an_edit_marches_only_the_tiles_it_can_reach_and_equals_a_fresh_render(qtbot, window):
    """A move of a node re-renders: the frame's tiles that its skeleton's boxes (before
    and after) cannot reach are copied from the last frame of the pass, and the refined
    frame is a from-scratch render of the edited stage bit for bit; a camera move
    renders the whole frame."""
    from celhair.render.renderer import RenderOptions, render_frame
    from celhair.render.scene import read_scene

    window.session.select(TAIL, 0, 5)
    window.edit("move", lambda: window.session.move((0.0, 0.0, 0.01)))
    qtbot.waitUntil(window.refined_ready, timeout=WAIT_MS)
    assert 0.0 < window.worker.marched_shares[-1] < 0.5
    assert window.last_refined.marched_share == window.worker.marched_shares[-1]
    fresh = render_frame(
        read_scene(window.session.stage, 1.0, file=str(window.session.path), resolution=SIZE),
        RenderOptions(outlines=window.show_outlines, cryptomatte=False),
    )
    shown = window.last_refined.frame
    for name in ("beauty", "depth", "ids", "normal", "intensity", "material", "outline"):
        assert np.array_equal(getattr(shown, name), getattr(fresh, name)), name
    window.use_shot_camera = False  # the orbit camera, moved
    window.orbit.orbit(4.0, 0.0)
    window.changed(camera_only=True)
    generation = window.generation
    qtbot.waitUntil(
        lambda: window.refined_ready() and window.last_refined.job.generation == generation, timeout=WAIT_MS
    )
    assert window.last_refined.marched_share == 1.0


def test_the_overlay_is_drawn_again_only_when_what_it_shows_changes(qtbot, window):
    """A new frame from the worker paints over the overlay drawn before; a selection or
    an edit (new node positions) draws it again, with the selected node highlighted."""
    viewport = window.viewport
    viewport.repaint()
    drawn = viewport._overlay[1]
    window._on_rendered(window.last_refined)  # the same frame delivered again
    viewport.repaint()
    assert viewport._overlay[1] is drawn

    ref = _clickable(window, 0)
    window.session.select(*ref)
    viewport.repaint()
    redrawn = viewport._overlay[1]
    assert redrawn is not drawn
    p = _node_pixel(window, ref)
    highlight = [redrawn.pixelColor(p.x() + dx, p.y() + dy) for dx in range(-6, 7) for dy in range(-6, 7)]
    assert any(c.red() > 200 and 120 < c.green() < 220 and c.blue() < 120 for c in highlight)

    window.edit("move", lambda: window.session.move((0.0, 0.01, 0.0)))
    viewport.repaint()
    assert viewport._overlay[1] is not redrawn
    qtbot.waitUntil(window.refined_ready, timeout=WAIT_MS)


def _rgb(image) -> np.ndarray:
    """The RGB channels of a 32-bit QImage, (height, width, 3) as ints."""
    view = np.frombuffer(image.constBits(), np.uint8).reshape(image.height(), image.bytesPerLine() // 4, 4)
    return view[:, : image.width(), 2::-1].astype(int)  # B, G, R, A in memory


def test_frames_are_made_ready_to_paint_on_the_render_thread(qtbot, window, monkeypatch):
    """Each frame reaches the UI thread as an opaque image of the viewport's size, made on
    the render thread: the coarse pass scaled up, every frame over the background, so a
    paint copies it 1:1."""
    import threading

    from PySide6.QtGui import QImage

    from celhair.editor import window as window_module

    made_on = []
    make = window_module.display_image
    monkeypatch.setattr(
        window_module, "display_image", lambda *a: (made_on.append(threading.current_thread()), make(*a))[1]
    )
    window.direct_refine_seconds = 0.0  # the coarse pass first
    shown = {}
    window.rendered.connect(lambda result: shown.setdefault(result.job.kind, result))
    window.edit("radius", lambda: (window.session.select(TAIL, 0, 3), window.session.scale_radius(1.02)))
    qtbot.waitUntil(lambda: window.refined_ready() and "refined" in shown, timeout=WAIT_MS)
    assert set(shown) == {"coarse", "refined"}
    assert made_on and threading.main_thread() not in made_on
    background = np.array(window_module.BACKGROUND.getRgb()[:3])
    for kind, result in shown.items():
        image = result.display
        assert (image.width(), image.height()) == SIZE and image.format() == QImage.Format_RGB32, kind
    refined = shown["refined"]
    rgba = refined.rgba.astype(float)
    alpha = rgba[..., 3:] / 255.0
    expected = rgba[..., :3] * alpha + background * (1.0 - alpha)
    assert np.abs(_rgb(refined.display) - expected).max() <= 1.0
    assert window.image is refined.display


def _alpha(image) -> np.ndarray:
    """The alpha channel of an ARGB32 QImage, (height, width)."""
    view = np.frombuffer(image.constBits(), np.uint8).reshape(image.height(), image.bytesPerLine() // 4, 4)
    return view[:, : image.width(), 3]


def test_a_dense_groom_draws_every_curve_segment_in_the_overlay(qtbot, window, monkeypatch):
    """Past DENSE_NODES the overlay draws each curve's node polyline as point pairs in one
    call: every segment is on the overlay image (a pixel at its middle)."""
    from celhair.editor import window as window_module

    monkeypatch.setattr(window_module, "DENSE_NODES", 10)
    window._overlay_world = None  # the geometry is read again, dense this time
    window.changed(camera_only=True)
    nodes = window.nodes
    assert nodes.dense and nodes.polylines == []
    counts = np.concatenate([window.session.skeletons(p).counts for p in window.session.skeleton_paths()])
    assert nodes.segments.size() == 2 * int((counts - 1).sum())
    window.viewport.repaint()
    alpha = _alpha(window.viewport._overlay[1])
    pairs = np.array([(p.x(), p.y()) for p in nodes.segments]).reshape(-1, 2, 2)
    middle = np.round(pairs.mean(axis=1)).astype(int)
    inside = ((middle >= 1) & (middle < np.array(SIZE) - 1)).all(axis=1)
    assert inside.sum() > 10
    for x, y in middle[inside]:
        assert alpha[y - 1 : y + 2, x - 1 : x + 2].max() > 0, (x, y)
    qtbot.waitUntil(window.refined_ready, timeout=WAIT_MS)


def test_ctrl_wheel_scales_the_selected_radius(qtbot, window):
    ref = _clickable(window, 0)
    pos = _node_pixel(window, ref)
    qtbot.mouseClick(window.viewport, Qt.LeftButton, pos=pos)
    assert window.session.selection == [ref]
    sk = window.session.skeletons(TAIL)
    index = sk.offsets[ref[1]] + ref[2]
    radius = sk.radius[index]
    _wheel(window.viewport, pos, 2, Qt.ControlModifier)
    spec = window.session.layer.GetPrimAtPath(TAIL)
    authored = np.array(spec.attributes["primvars:celhair:radius"].default)
    assert authored[index] == pytest.approx(radius * 1.1**2, rel=1e-5)
    assert np.array(spec.attributes["widths"].default)[index] == pytest.approx(2 * radius * 1.1**2, rel=1e-5)
    others = np.delete(np.arange(len(authored)), index)
    np.testing.assert_allclose(authored[others], sk.radius[others], rtol=1e-6)


def test_ctrl_drag_scales_the_selected_weight_and_undo_restores_the_layer(qtbot, window):
    empty = window.session.layer.ExportToString()
    ref = _clickable(window, 1)
    pos = _node_pixel(window, ref)
    sk = window.session.skeletons(TAIL)
    index = sk.offsets[ref[1]] + ref[2]
    weight = sk.weight.copy()
    viewport = window.viewport
    qtbot.mousePress(viewport, Qt.LeftButton, Qt.ControlModifier, pos=pos)
    assert window.session.selection == [ref]
    for dy in (-20, -60, -100):  # up 100 pixels: x2
        qtbot.mouseMove(viewport, pos=pos + QPoint(3, dy))
    qtbot.mouseRelease(viewport, Qt.LeftButton, Qt.ControlModifier, pos=pos + QPoint(3, -100))
    assert window.undo_stack.count() == 1  # the whole drag is one step

    spec = window.session.layer.GetPrimAtPath(TAIL)
    authored = np.array(spec.attributes["primvars:celhair:weight"].default, dtype=np.float64)
    assert authored[index] == pytest.approx(2.0 * weight[index], rel=1e-5)
    others = np.delete(np.arange(len(authored)), index)
    np.testing.assert_array_equal(authored[others], weight[others])
    assert window.session.skeletons(TAIL).weight[index] == pytest.approx(2.0 * weight[index], rel=1e-5)

    qtbot.keyClick(viewport, Qt.Key_Z, Qt.ControlModifier)
    assert window.session.layer.ExportToString() == empty


def test_keys_insert_delete_mirror_and_undo_all(qtbot, window):
    empty = window.session.layer.ExportToString()
    counts = window.session.skeletons(TAIL).counts.copy()
    viewport = window.viewport
    _, curve, node = ref = _clickable(window, 1)
    qtbot.mouseClick(viewport, Qt.LeftButton, pos=_node_pixel(window, ref))
    qtbot.keyClick(viewport, Qt.Key_I)
    assert window.session.skeletons(TAIL).counts[curve] == counts[curve] + 1
    assert window.session.selection == [(TAIL, curve, node + 1)]
    qtbot.keyClick(viewport, Qt.Key_A)  # the whole skeleton of the selected node
    assert len(window.session.selection) == counts[curve] + 1
    qtbot.keyClick(viewport, Qt.Key_M)
    assert window.session.skeletons(TAIL).curve_count == counts.size + 1
    qtbot.keyClick(viewport, Qt.Key_Delete)
    assert window.session.skeletons(TAIL).curve_count == counts.size
    assert window.undo_stack.count() == 3
    for _ in range(3):
        qtbot.keyClick(viewport, Qt.Key_Z, Qt.ControlModifier)
    assert window.session.layer.ExportToString() == empty
    np.testing.assert_array_equal(window.session.skeletons(TAIL).counts, counts)


def test_box_select_then_frame_and_orbit_keep_rendering(qtbot, window):
    viewport = window.viewport
    qtbot.mousePress(viewport, Qt.LeftButton, pos=QPoint(1, 1))
    qtbot.mouseMove(viewport, pos=QPoint(SIZE[0] - 2, SIZE[1] - 2))
    qtbot.mouseRelease(viewport, Qt.LeftButton, pos=QPoint(SIZE[0] - 2, SIZE[1] - 2))
    visible = int(
        ((window.nodes.pixels >= 1) & (window.nodes.pixels <= np.array(SIZE) - 2)).all(axis=1).sum()
    )
    assert len(window.session.selection) == visible > 0
    qtbot.keyClick(viewport, Qt.Key_F)
    assert not window.use_shot_camera
    qtbot.waitUntil(window.refined_ready, timeout=WAIT_MS)
    # the framed selection's nodes are all inside the view
    pixels = window.nodes.pixels
    assert ((pixels >= 0) & (pixels <= np.array(SIZE))).all()
    qtbot.mousePress(viewport, Qt.MiddleButton, pos=QPoint(100, 90))
    qtbot.mouseMove(viewport, pos=QPoint(140, 80))
    qtbot.mouseRelease(viewport, Qt.MiddleButton, pos=QPoint(140, 80))
    qtbot.waitUntil(window.refined_ready, timeout=WAIT_MS)
    assert window.session.undo_labels == []  # navigation is not an edit


def test_refined_viewport_equals_celhair_render(qtbot, window, shot, tmp_path):
    import OpenImageIO as oiio

    from celhair.render.colour import ColourPipeline
    from celhair.render.frames import metadata
    from celhair.render.image import write_exr

    result = window.last_refined
    scene = result.job.scene
    assert (scene.width, scene.height) == SIZE and scene.camera.path == "/Cameras/Main"
    # written as celhair render writes its frames: beauty and AOVs (the viewport renders
    # no Cryptomatte: compared with the render's other channels, every one of them)
    header = metadata(scene, result.job.options, ColourPipeline(), str(shot))
    view = write_exr(result.frame, tmp_path / "viewport.exr", header)
    rendered = run_cli(
        "render", shot, "-o", tmp_path / "render.####.exr", "--frames", "1", "--res", "320x180", "-q"
    )
    assert rendered.code == 0, rendered.err
    names = oiio.ImageBuf(str(view)).spec().channelnames
    full = oiio.ImageBuf(str(tmp_path / "render.0001.exr"))
    assert any(n.startswith("Crypto") for n in full.spec().channelnames)
    assert set(names) < set(full.spec().channelnames) and len(names) >= 8
    assert oiio.ImageBufAlgo.channels(full, tuple(names)).write(str(tmp_path / "render_channels.exr"))
    diff = run_cli("diff", view, tmp_path / "render_channels.exr")
    assert diff.code == 0, diff.out + diff.err
    pixels, _ = read_image(view)
    assert (pixels[..., 3] > 0.5).mean() > 0.02  # the hair and head are in the picture


def test_panel_threshold_and_material_edit_the_layer(qtbot, window):
    window._spin["threshold"].setValue(0.3)
    window._spin["t_diffuse"].setValue(0.5)
    spec = window.session.layer.GetPrimAtPath(TAIL)
    assert spec.attributes["celhair:threshold"].default == pytest.approx(0.3)
    assert window.session.material_inputs()["t_diffuse"] == pytest.approx(0.5)
    assert window.undo_stack.count() == 2
    qtbot.waitUntil(window.refined_ready, timeout=WAIT_MS)


def test_screenshot_command_saves_the_whole_window(shot, tmp_path):
    png = tmp_path / "editor.png"
    done = run_celhair_process("edit", shot, "--screenshot", png, "--size", "320x180")
    assert done.returncode == 0, done.stderr
    pixels, spec = read_image(png)
    assert spec.width > SIZE[0] and spec.height > SIZE[1]  # viewport plus panel and status bar
    assert pixels[..., :3].std() > 0.05
    assert not (shot.parent / "edits.usda").exists()  # nothing edited, nothing written


def test_bad_input_on_the_command_line_is_one_line_and_exit_2(shot, tmp_path):
    not_usd = tmp_path / "not.usda"
    not_usd.write_text("hello\n")
    result = run_cli("edit", not_usd, "--screenshot", tmp_path / "x.png")
    assert result.code == 2 and len(result.err.strip().splitlines()) == 1
    assert "not a USD file" in result.err
    locked = shot.parent / "locked.usda"
    locked.write_text("#usda 1.0\n")
    os.chmod(locked, 0o444)
    result = run_cli("edit", shot, "--layer", locked, "--screenshot", tmp_path / "x.png")
    assert result.code == 2 and "read-only" in result.err and len(result.err.strip().splitlines()) == 1
    assert locked.read_text() == "#usda 1.0\n"
    assert not (tmp_path / "x.png").exists()


def test_help_lists_every_flag_and_an_example():
    result = run_cli("edit", "--help")
    assert result.code == 0
    for flag in ("--layer", "--size", "--screenshot", "--timeout", "example:"):
        assert flag in result.out


def test_fingertip_dock_replays_a_session_into_undoable_strokes(qtbot, window, pedal_session):
    from celhair.editor.fingertip_drawing import FingertipDrawing

    curves = window.session.skeletons(TAIL).curve_count
    qtbot.keyClick(window.viewport, Qt.Key_T)
    assert window.fingertips.isVisible()
    window.fingertips.source_edit.setText(f"session:{pedal_session}")
    qtbot.mouseClick(window.fingertips.open_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: not window.fingertips.running(), timeout=WAIT_MS)
    qtbot.waitUntil(lambda: window.fingertips.strokes_committed == 2, timeout=WAIT_MS)
    assert window.fingertips.image.pixmap() is not None and not window.fingertips.image.pixmap().isNull()
    assert window.undo_stack.count() == 2
    sk = window.session.skeletons(TAIL)
    assert sk.curve_count == curves + 2
    # the same strokes as the headless replay
    drawn = window.session.read_skeletons()[0]
    window.undo_stack.undo()
    window.undo_stack.undo()
    assert window.session.skeletons(TAIL).curve_count == curves
    replay = FingertipDrawing(window.session, f"session:{pedal_session}")
    replay.run()
    replay.close()
    np.testing.assert_array_equal(window.session.read_skeletons()[0].points, drawn.points)


def _ping_pong_sequence(shared_data, folder, rounds: int = 6):
    """The recorded SR305 hand frames forth and back ``rounds`` times as one ``seq:``
    folder of links (frame numbers 0.., 1/30 s apart) beside a link to their readme."""
    recorded = shared_data / "hand-depth-sr305" / "20210326-230536"
    frames = sorted(recorded.glob("*.png"), key=lambda p: int(p.stem))
    order = (frames + frames[::-1]) * rounds
    folder.mkdir()
    (folder / "readme.txt").symlink_to(recorded.parent / "readme.txt")
    for number, frame in enumerate(order):
        (folder / f"{number}.png").symlink_to(frame)
    return folder


def test_holding_space_grows_a_live_stroke_and_release_commits_one(qtbot, window, shared_data, tmp_path):
    seq = _ping_pong_sequence(shared_data, tmp_path / "seq")
    before = window.session.layer.ExportToString()
    curves = window.session.skeletons(TAIL).curve_count
    dock = window.fingertips
    qtbot.keyClick(window.viewport, Qt.Key_T)
    dock.source_edit.setText(f"seq:{seq}")
    qtbot.mouseClick(dock.open_button, Qt.LeftButton)
    assert dock.running() and dock.drawing.space_bar  # no recorded triggers: the space bar draws
    qtbot.wait(300)
    assert dock.strokes_committed == 0 and len(dock.live_stroke) == 0  # nothing drawn without Space
    window.viewport.setFocus()
    qtbot.keyPress(window.viewport, Qt.Key_Space)
    grown = []

    def three_nodes() -> bool:
        grown.append(len(dock.live_stroke))
        return grown[-1] >= 3

    qtbot.waitUntil(three_nodes, timeout=WAIT_MS)
    assert dock.running(), "the sequence ended before the stroke grew"
    assert dock.strokes_committed == 0 and window.undo_stack.count() == 0  # live, not yet committed
    assert max(grown) > min(grown)  # it grew while the key was held
    qtbot.keyRelease(window.viewport, Qt.Key_Space)
    qtbot.waitUntil(lambda: dock.strokes_committed == 1, timeout=WAIT_MS)
    assert window.undo_stack.count() == 1
    assert window.session.skeletons(TAIL).curve_count == curves + 1
    dock.stop()
    assert dock.strokes_committed == 1  # exactly one: nothing more after the release
    window.undo_stack.undo()
    assert window.session.layer.ExportToString() == before


def test_fingertip_dock_reports_a_source_that_cannot_open(qtbot, window, tmp_path):
    window.fingertips.show()
    window.fingertips.source_edit.setText(f"seq:{tmp_path / 'missing'}")
    qtbot.mouseClick(window.fingertips.open_button, Qt.LeftButton)
    assert window.last_error and "no such folder" in window.last_error
    assert not window.fingertips.running() and window.session.undo_labels == []


@pytest.fixture
def sim_window(qtbot, shot):
    """The window on a simulated shot: a sim layer sampled at frames 1-3 (the rest pose
    sinking 1 mm a frame) sublayered over the shot, as celhair sim lays it out."""
    from tests.editor.stages import write_sim_layers

    write_sim_layers(shot)
    sim_bytes = (shot.parent / "sim.usdc").read_bytes()
    session = Session(shot.parent / "sim.shot.usda")
    win = EditorWindow(session, size=SIZE)
    win.ask_on_close = False
    qtbot.addWidget(win)
    win.show()
    win.activateWindow()
    qtbot.waitActive(win)
    qtbot.waitUntil(win.refined_ready, timeout=WAIT_MS)
    yield win
    win.worker.stop()
    session.close()
    assert (shot.parent / "sim.usdc").read_bytes() == sim_bytes, "the sim layer changed"


def _hair_points(win):
    return win.last_refined.job.scene.hair[0].points


def test_timeline_plays_the_sim_and_edits_show_the_rest_pose(qtbot, sim_window):
    win = sim_window
    rest = win.session.skeletons(TAIL).world_points()
    np.testing.assert_allclose(_hair_points(win), rest, atol=1e-6)  # the rest pose first
    win.slider.setValue(3)
    assert win.view_frame == 3.0 and not win.rest_button.isChecked()
    qtbot.waitUntil(win.refined_ready, timeout=WAIT_MS)
    from pxr import UsdGeom

    local = win.session.skeletons(TAIL).points + [0, 0, -0.002]  # the sim's frame 3
    m = np.array(UsdGeom.XformCache(3.0).GetLocalToWorldTransform(win.session.stage.GetPrimAtPath(TAIL)))
    np.testing.assert_allclose(_hair_points(win), local @ m[:3, :3] + m[3, :3], atol=1e-5)
    qtbot.mouseClick(win.play_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: win.view_frame == 1.0, timeout=WAIT_MS)  # it wrapped around
    qtbot.mouseClick(win.play_button, Qt.LeftButton)
    assert not win._play_timer.isActive()
    # an edit goes back to the rest pose and makes the sim stale
    assert not win.resim_button.isEnabled()
    win.session.select(TAIL, 0, 4)
    win.edit("radius", lambda: win.session.scale_radius(1.5))
    assert win.view_frame is None and win.rest_button.isChecked()
    assert "sim.usdc is stale" in win.status.text() and win.resim_button.isEnabled()
    qtbot.waitUntil(win.refined_ready, timeout=WAIT_MS)
    assert win.last_refined.job.scene.hair[0].radius.max() > 0


def test_resimulate_writes_a_new_sim_layer_from_the_edits(qtbot, sim_window):
    from celhair.fileio import open_stage

    win = sim_window
    win.session.select(TAIL, 0, None)
    win.edit("move", lambda: win.session.move((0.0, 0.0, 0.01)))
    qtbot.mouseClick(win.resim_button, Qt.LeftButton)
    assert win.resim is not None and win.session.edit_layer.exists()  # saved first
    qtbot.waitUntil(lambda: win.resim is None, timeout=600_000)
    assert win.last_error is None, win.last_error
    out = win.session.edit_layer.parent / "sim.edited.usdc"
    assert out.is_file() and out.with_suffix(".shot.usda").is_file()
    assert "wrote sim.edited.usdc" in win.status.text()
    stage = open_stage(out.with_suffix(".shot.usda"))
    attr = stage.GetPrimAtPath(TAIL).GetAttribute("points")
    assert attr.GetTimeSamples() == [1.0, 2.0, 3.0]
    # the new simulation starts from the edited rest pose (rooted nodes follow the head)
    edited = np.array(win.session.skeletons(TAIL).points)
    first = np.array(attr.Get(1.0))
    np.testing.assert_allclose(first[0], edited[0], atol=1e-5)


def test_closing_with_unsaved_edits_asks_and_saves(qtbot, window):
    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QMessageBox

    window.session.select(TAIL, 0, 2)
    window.edit("radius", lambda: window.session.scale_radius(1.2))
    window.ask_on_close = True
    asked = []

    def answer(button):
        box = QApplication.activeModalWidget()
        if not isinstance(box, QMessageBox):
            QTimer.singleShot(50, lambda: answer(button))
            return
        asked.append(box.text())
        box.button(button).click()

    QTimer.singleShot(50, lambda: answer(QMessageBox.Cancel))
    window.close()
    assert window.isVisible() and asked and "edits.usda" in asked[0]  # Cancel keeps it open
    assert not window.session.edit_layer.exists()
    QTimer.singleShot(50, lambda: answer(QMessageBox.Save))
    window.close()
    assert not window.isVisible() and len(asked) == 2
    assert window.session.edit_layer.exists() and not window.session.dirty


def test_drawing_a_skeleton_by_clicks_on_the_surface_and_the_head_plane(qtbot, window):
    viewport = window.viewport
    curves = window.session.skeletons(TAIL).curve_count
    frame = window.last_refined.frame
    hit = np.argwhere(frame.ids > 0)[len(np.argwhere(frame.ids > 0)) // 2]  # a pixel showing hair or head
    empty = QPoint(5, SIZE[1] - 5)
    assert frame.ids[empty.y(), empty.x()] == 0
    qtbot.keyClick(viewport, Qt.Key_N)
    qtbot.mouseClick(viewport, Qt.LeftButton, pos=QPoint(int(hit[1]), int(hit[0])))
    qtbot.mouseClick(viewport, Qt.LeftButton, pos=empty)
    qtbot.keyClick(viewport, Qt.Key_Return)
    sk = window.session.skeletons(TAIL)
    assert sk.curve_count == curves + 1 and window.undo_stack.count() == 1
    drawn = sk.world_points()[sk.curve(curves)]
    np.testing.assert_allclose(drawn[0], frame.position[hit[0], hit[1]], atol=1e-5)  # on the surface
    origin, _ = window.session.head_frame()
    camera = window.camera()
    head_depth = float(-((origin - camera.origin) @ camera.back))
    assert float(-((drawn[1] - camera.origin) @ camera.back)) == pytest.approx(head_depth, rel=1e-5)
    np.testing.assert_allclose(camera.project(drawn[1:2], *SIZE)[0], [empty.x(), empty.y()], atol=1e-3)
