"""Editor benchmark: the viewport latencies of ``celhair edit``, each beside a plain
``celhair render`` of the same frame (``render_frame`` of ``read_scene``) in this run.

- ``edit_to_refined``: on the side tail at 960x540, the real window (Qt's
  offscreen platform): a radius edit until its refined frame is in (the edit,
  the stage read, the refined pass on the worker thread, alone where the last
  refined frame predicts it cheap: ``edit_first_pass``); target 100 ms; beside
  the same edits with the coarse pass always first (``..._coarse_first``).
- ``coarse_updates_per_second``: the full-head benchmark groom's coarse pass
  (1/4 resolution of 960x540) per second, target >= 10; ``refined_seconds``:
  its refined 960x540 frame, target < 1 s.
- ``drag``: the full head in the real window, one skeleton's middle node moved
  again and again as a drag does: the seconds from each move to its coarse frame
  on screen (the stage read, the field rebuilt for the moved skeleton alone, the
  coarse pass), as updates per second, and from the last move to its refined frame;
  beside the same drag with every move rebuilding the whole field and
  ``coarse_seconds`` (the coarse pass with every part built already), both of this
  run; ``drag_coarse_480x270``: the same drag with the coarse pass at 480x270 (a
  quarter of the pixels), the target's resolution.
- Stages (``stages``, ``move_to_coarse_stages``, ``last_move_to_refined_stages``):
  where an edit's time goes on its way to the screen (the window's StageClock):
  edit (the Session call and its undo step), panel, scene (the stage read), queue
  (until the worker takes the job: a cancelled frame stopping), digests, each part
  of the hair layer's build (timed in C++: spans, span_boxes and packet_boxes are
  the Embree scenes, cell_grid the field's lists), surfaces, march, finishing
  (shade clean-up, outlines), display (OCIO, 8 bit), delivery (the signal to the UI
  thread) and paint (the frame and the overlay on screen); a refined frame's stages
  follow its coarse one's (``coarse ...``). Medians in seconds and as shares of the
  median whole.
- ``orbit``: the same window orbiting its orbit camera 4 degrees at a time, each move
  until its coarse frame is on screen (the field is re-marched, not rebuilt), as
  updates per second, at the viewport's coarse pass and at 480x270.
- ``longest_ui_stall_ms``: the real window (Qt's offscreen platform) while it
  orbits and re-renders the full head for a few seconds, a 5 ms QTimer measuring
  the longest gap of the event loop; ``longest_ui_stall_refining_ms``: the same
  from opening the window until the full head's refined frame is in (the
  finishing passes and display conversion run then); target 30 ms.
  ``longest_ui_stall_idle_ms``: the same window rendering nothing for as long,
  the machine's own scheduling noise under its load (the baseline of the two).

Latency is wall-clock by nature: read it with ``load_average`` and against the
``render_seconds`` baseline of the same run.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import best_of, ratio

RESOLUTION = (960, 540)
TAIL = "/Character/Head/Hair/SideTail"


def _render_seconds(shot: Path, resolution) -> float:
    from celhair.fileio import open_stage
    from celhair.render.renderer import render_frame
    from celhair.render.scene import read_scene

    stage = open_stage(shot)
    return best_of(lambda: render_frame(read_scene(stage, 1.0, file=str(shot), resolution=resolution)))


def _open_window(shot: Path):
    """The real editor window on Qt's offscreen platform: (app, session, window)."""
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6.QtWidgets import QApplication

    from celhair.editor import Session
    from celhair.editor.window import EditorWindow

    app = QApplication.instance() or QApplication(["bench"])
    app.setQuitOnLastWindowClosed(False)  # several windows, one after another
    session = Session(shot)
    window = EditorWindow(session, size=RESOLUTION)
    window.ask_on_close = False
    window.show()
    return app, session, window


def _first_passes(window) -> dict[int, str]:
    """Per generation, the pass the window submitted first for it ("coarse" or
    "refined": a refined frame predicted cheap skips the coarse pass)."""
    first: dict[int, str] = {}
    submit = window.worker.submit
    window.worker.submit = lambda job: (first.setdefault(job.generation, job.kind), submit(job))
    return first


def _edit_to_refined(shot: Path, repeat: int = 3, coarse_first: bool = False) -> dict:
    """The real window (offscreen): a radius edit until its refined frame is in (through
    the worker thread: the refined pass alone where the last refined frame predicts it
    cheap, else the coarse pass first). ``coarse_first``: always the coarse pass first
    (the baseline)."""
    app, session, window = _open_window(shot)
    if coarse_first:
        window.direct_refine_seconds = 0.0
    passes = _first_passes(window)

    def wait_refined() -> None:
        _wait(app, lambda: _on_screen(window, "refined"))

    wait_refined()
    session.select(TAIL, 0, 5)
    best, coarse, stages, kinds = float("inf"), float("inf"), [], []
    for _ in range(repeat):
        start = time.perf_counter()
        window.edit("radius", lambda: session.scale_radius(1.01))
        wait_refined()
        best = min(best, time.perf_counter() - start)
        coarse = min(coarse, window.render_seconds.get("coarse", float("inf")))
        stages.append(window.shown_stages["refined"])
        kinds.append(passes[window.generation])
    window.worker.stop()
    window.close()
    session.close()
    return {
        "edit_to_refined_seconds": best,
        "coarse_seconds": coarse,
        "first_pass_per_edit": kinds,
        "stages": stage_table(stages),
    }


def _wait(app, done, seconds: float = 120.0) -> None:
    """Runs the window's event loop until ``done()`` or ``seconds`` pass."""
    deadline = time.monotonic() + seconds
    while not done() and time.monotonic() < deadline:
        app.processEvents()
        time.sleep(0.0005)


def _on_screen(window, kind: str) -> bool:
    """The window's current generation has its ``kind`` frame painted."""
    return window.shown_generation.get(kind) == window.generation


def stage_table(runs: list[dict[str, float]]) -> dict:
    """Per stage of an edit's way to the screen (the window's StageClock), the median
    seconds over ``runs`` and that median's share of the median whole."""
    names = list(dict.fromkeys(name for run in runs for name in run))
    median = {name: float(np.median([run.get(name, 0.0) for run in runs])) for name in names}
    total = float(np.median([sum(run.values()) for run in runs]))
    return {
        "total_seconds": total,
        "seconds": median,
        "share_of_total": {name: (v / total if total > 0 else 0.0) for name, v in median.items()},
    }


def _drag(shot: Path, moves: int = 8, incremental: bool = True, coarse_divisor: int | None = None) -> dict:
    """The full head's window: move one skeleton's middle node ``moves`` times, each
    time until its coarse frame is on screen, then until the refined frame is. Not
    ``incremental``: every move rebuilds the whole field (the baseline).
    ``coarse_divisor``: the coarse pass at 1/that of the resolution per side (default
    the viewport's, render_worker.COARSE_DIVISOR)."""
    from celhair.editor import render_worker

    share, divisor = render_worker.INCREMENTAL_SHARE, render_worker.COARSE_DIVISOR
    render_worker.INCREMENTAL_SHARE = share if incremental else -1.0
    render_worker.COARSE_DIVISOR = coarse_divisor or divisor
    try:
        return _drag_window(shot, moves)
    finally:
        render_worker.INCREMENTAL_SHARE, render_worker.COARSE_DIVISOR = share, divisor


def _drag_window(shot: Path, moves: int) -> dict:
    app, session, window = _open_window(shot)
    _wait(app, window.refined_ready)
    passes = _first_passes(window)
    (prim,) = session.skeleton_paths()
    session.select(prim, 600, 6)
    coarse, stages = [], []
    for i in range(moves):
        start = time.perf_counter()
        window.edit("move", lambda i=i: session.move((0.0, 0.002 * (-1) ** i, 0.001)))
        _wait(app, lambda: _on_screen(window, "coarse"))  # this move's coarse frame is on screen
        coarse.append(time.perf_counter() - start)
        stages.append(window.shown_stages["coarse"])
        if i == 0:
            first_pass = passes[window.generation]
    start = time.perf_counter()
    _wait(app, lambda: _on_screen(window, "refined"))
    refined = time.perf_counter() - start + coarse[-1]
    refined_stages = window.shown_stages["refined"]
    rebuilt = window.worker.rebuilt_curves
    window.worker.stop()
    window.close()
    session.close()
    median = float(np.median(coarse))
    return {
        "move_to_coarse_median_seconds": median,
        "drag_coarse_updates_per_second": 1.0 / median,
        "move_to_refined_seconds": refined,
        "first_move_first_pass": first_pass,  # the full head is predicted heavy: coarse first
        "curves_rebuilt_per_move": rebuilt,
        "move_to_coarse_stages": stage_table(stages),
        "last_move_to_refined_stages": stage_table([refined_stages]),
    }


def _coarse_and_refined(shot: Path) -> tuple[float, float]:
    from celhair.editor.render_worker import coarse_scene
    from celhair.fileio import open_stage
    from celhair.render.renderer import render_frame
    from celhair.render.scene import read_scene

    stage = open_stage(shot)
    coarse = best_of(
        lambda: render_frame(coarse_scene(read_scene(stage, 1.0, file=str(shot), resolution=RESOLUTION)))
    )
    return coarse, _render_seconds(shot, RESOLUTION)


def _idle_stall(shot: Path, seconds: float = 4.0) -> float:
    """The event loop's longest gap in the same window with nothing to render or move:
    the machine's own scheduling noise, the baseline of the stalls above."""
    from celhair.editor.render_worker import RenderWorker

    submit = RenderWorker.submit
    RenderWorker.submit = lambda self, job: None
    try:
        return _longest_stall(shot, seconds, orbit=False, until_refined=False)["longest_ui_stall_ms"]
    finally:
        RenderWorker.submit = submit


def _orbit(shot: Path, moves: int = 12, coarse_divisor: int | None = None) -> dict:
    """The full head's window: orbit the camera by 4 degrees ``moves`` times, each time
    until its coarse frame is on screen (a camera change re-marches the field as it
    is: nothing is rebuilt); ``coarse_divisor`` as for ``_drag``."""
    from celhair.editor import render_worker

    divisor = render_worker.COARSE_DIVISOR
    render_worker.COARSE_DIVISOR = coarse_divisor or divisor
    try:
        app, session, window = _open_window(shot)
        _wait(app, window.refined_ready)
        window.use_shot_camera = False  # the orbit camera (through the shot's, orbiting moves nothing)
        coarse = []
        for _ in range(moves):
            start = time.perf_counter()
            window.orbit.orbit(4.0, 0.0)
            window.changed(camera_only=True)
            _wait(app, lambda: _on_screen(window, "coarse"))
            coarse.append(time.perf_counter() - start)
        window.worker.stop()
        window.close()
        session.close()
    finally:
        render_worker.COARSE_DIVISOR = divisor
    median = float(np.median(coarse))
    return {"orbit_to_coarse_median_seconds": median, "orbit_coarse_updates_per_second": 1.0 / median}


def _longest_stall(shot: Path, seconds: float = 4.0, orbit: bool = True, until_refined: bool = True) -> dict:
    """The event loop's longest gap: while orbiting at 10 Hz for ``seconds`` (each move
    cancels the render in flight), or (``orbit`` False) from opening the window until
    its refined frame is in (the coarse and refined passes with their finishing and
    display conversion on the worker thread). The clock starts once the window has
    laid itself out and read its overlay (opening, not rendering)."""
    from PySide6.QtCore import QElapsedTimer, QTimer

    app, session, window = _open_window(shot)
    deadline = time.monotonic() + 60
    while window.nodes is None and time.monotonic() < deadline:  # the window's first layout and overlay
        app.processEvents()
        time.sleep(0.001)
    clock = QElapsedTimer()
    clock.start()
    gaps, last = [], [clock.elapsed()]

    def tick():
        now = clock.elapsed()
        gaps.append(now - last[0])
        last[0] = now
        if not orbit and until_refined and window.refined_ready():
            app.quit()

    renders = []
    window.rendered.connect(lambda result: renders.append(result.job.kind))
    ticker = QTimer()
    ticker.timeout.connect(tick)
    ticker.start(5)
    mover = QTimer()
    mover.timeout.connect(lambda: (window.orbit.orbit(4.0, 0.0), window.changed(camera_only=True)))
    if orbit:
        window.use_shot_camera = False  # the orbit camera (through the shot's, orbiting moves nothing)
        mover.start(100)
    QTimer.singleShot(int(1000 * (120.0 if until_refined and not orbit else seconds)), app.quit)
    app.exec()
    mover.stop()
    ticker.stop()
    window.worker.stop()
    window.close()
    session.close()
    gaps = np.array(gaps[5:] or [0])
    return {
        "longest_ui_stall_ms": float(gaps.max()),
        "median_tick_ms": float(np.median(gaps)),
        "frames_rendered_meanwhile": len(renders),
    }


def run() -> dict:
    import celhair  # noqa: F401
    from benchmarks.bench_render import full_head_groom
    from celhair.examples import write_example

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        write_example("side-tail", tmp / "side-tail")
        tail = tmp / "side-tail" / "shot.usda"
        (tmp / "full-head").mkdir()
        head = full_head_groom(tmp / "full-head")
        tail_render = _render_seconds(tail, RESOLUTION)
        edit = _edit_to_refined(tail)
        tail_edit = edit["edit_to_refined_seconds"]
        coarse_first = _edit_to_refined(tail, coarse_first=True)
        head_coarse, head_refined = _coarse_and_refined(head)
        drag = _drag(head)
        drag_whole = _drag(head, incremental=False)
        drag_quarter = _drag(head, coarse_divisor=2)  # the target's coarse pass: 480x270, 1/4 of the pixels
        orbit, orbit_quarter = _orbit(head), _orbit(head, coarse_divisor=2)
        stall = _longest_stall(head)
        refining = _longest_stall(head, orbit=False)
        idle = _idle_stall(head)
        result = {
            "resolution": f"{RESOLUTION[0]}x{RESOLUTION[1]}",
            "threads": os.cpu_count(),
            "load_average": os.getloadavg()[0],
            "side-tail": {
                "render_seconds": tail_render,
                "edit_to_refined_seconds": tail_edit,
                "edit_coarse_seconds": edit["coarse_seconds"],
                "edit_to_refined_over_render": tail_edit / tail_render,
                "edit_to_refined_stages": edit["stages"],
                "edit_first_pass": edit["first_pass_per_edit"],
                "edit_to_refined_coarse_first_seconds": coarse_first["edit_to_refined_seconds"],
                "skip_coarse_speedup": ratio(coarse_first["edit_to_refined_seconds"], tail_edit),
                "edit_to_refined_coarse_first_stages": coarse_first["stages"],
            },
            "full-head": {
                "render_seconds": head_refined,
                "coarse_seconds": head_coarse,
                "coarse_updates_per_second": 1.0 / head_coarse,
                "coarse_speedup_over_render": ratio(head_refined, head_coarse),
                **drag,
                "drag_move_to_coarse_over_coarse_pass": drag["move_to_coarse_median_seconds"] / head_coarse,
                "drag_rebuilding_whole_field": drag_whole,
                "drag_speedup_over_whole_field_rebuild": ratio(
                    drag_whole["move_to_coarse_median_seconds"], drag["move_to_coarse_median_seconds"]
                ),
                "drag_coarse_480x270": drag_quarter,
                **orbit,
                "orbit_coarse_480x270": orbit_quarter,
                **stall,
                "longest_ui_stall_refining_ms": refining["longest_ui_stall_ms"],
                "longest_ui_stall_idle_ms": idle,
            },
        }
        result["targets"] = {
            "edit_to_refined_under_100_ms": tail_edit < 0.1,
            "coarse_at_least_10_per_second": 1.0 / head_coarse >= 10.0,
            "drag_coarse_at_least_10_per_second": drag["drag_coarse_updates_per_second"] >= 10.0,
            "drag_coarse_480x270_at_least_10_per_second": drag_quarter["drag_coarse_updates_per_second"]
            >= 10.0,
            "orbit_coarse_at_least_10_per_second": orbit["orbit_coarse_updates_per_second"] >= 10.0,
            "orbit_coarse_480x270_at_least_10_per_second": orbit_quarter["orbit_coarse_updates_per_second"]
            >= 10.0,
            "refined_under_1_s": head_refined < 1.0,
            "ui_stall_under_30_ms": max(stall["longest_ui_stall_ms"], refining["longest_ui_stall_ms"]) < 30.0,
        }
        return result
