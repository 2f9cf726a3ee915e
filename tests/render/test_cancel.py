"""Cancelling a render between tiles: the viewport's way of dropping a stale frame."""

from __future__ import annotations

import threading
import time

import numpy as np

from benchmarks.bench_render import full_head_groom
from celhair.fileio import open_stage
from celhair.render.renderer import RenderOptions, render_frame
from celhair.render.scene import read_scene

THREADS = 2


def _scene(tmp_path, resolution=(960, 540)):
    shot = full_head_groom(tmp_path)
    return read_scene(open_stage(shot), 1.0, file=str(shot), resolution=resolution)


def test_uncancelled_render_counts_every_tile(tmp_path):
    scene = _scene(tmp_path, (64, 36))
    stats = render_frame(scene, RenderOptions(threads=THREADS)).stats
    assert stats["tiles"] == stats["tiles_total"] == 16 * 9
    assert stats["cancelled"] is False and stats["tiles_after_cancel"] == 0


def test_cancel_stops_a_full_head_refine_within_a_tile_per_thread(tmp_path):
    from celhair._core import render as core

    scene = _scene(tmp_path)
    token = core.CancelToken()
    result = {}
    worker = threading.Thread(
        target=lambda: result.update(frame=render_frame(scene, RenderOptions(threads=THREADS), cancel=token))
    )
    worker.start()
    deadline = time.monotonic() + 120
    while token.tiles_done < 200 and worker.is_alive() and time.monotonic() < deadline:
        time.sleep(0.002)
    token.cancel()
    worker.join(120)
    assert not worker.is_alive()
    frame = result["frame"]
    stats = frame.stats
    assert stats["cancelled"] is True
    assert stats["tiles"] < stats["tiles_total"]
    # only the tiles in flight when the cancel came finished after it: one per thread at most
    assert stats["tiles_after_cancel"] <= THREADS
    assert not frame.outline.any() and frame.lit is None  # a cancelled frame is not finished
    # tiles never started stay empty: fewer covered pixels than the full render has
    full = render_frame(scene, RenderOptions(threads=THREADS, outlines=False))
    assert (frame.alpha > 0).sum() < (full.alpha > 0).sum()
    assert np.array_equal(frame.alpha[frame.alpha > 0], full.alpha[frame.alpha > 0])


def test_a_token_cancelled_before_the_render_renders_nothing(tmp_path):
    from celhair._core import render as core

    scene = _scene(tmp_path, (64, 36))
    # a finished frame first, freed: its buffers are reused (BlockCache) by the next
    assert render_frame(scene, RenderOptions(threads=THREADS)).alpha.any()
    token = core.CancelToken()
    token.cancel()
    frame = render_frame(scene, RenderOptions(threads=THREADS), cancel=token)
    stats = frame.stats
    assert stats["tiles"] == 0 and stats["cancelled"] and stats["tiles_after_cancel"] == 0
    # every tile is empty, however its buffers were used before
    assert not frame.beauty.any()


def test_a_cancel_during_a_finishing_pass_skips_the_passes_after_it(tmp_path, monkeypatch):
    """A newer frame is waiting: a cancel arriving in the shade clean-up ends the frame
    there, with no outlines drawn after it."""
    from celhair._core import render as core
    from celhair.render import renderer

    scene = _scene(tmp_path, (96, 54))
    token = core.CancelToken()
    clean = renderer.clean_shade_regions
    monkeypatch.setattr(renderer, "clean_shade_regions", lambda *a: (token.cancel(), clean(*a))[1])
    frame = render_frame(scene, RenderOptions(threads=THREADS), cancel=token)
    assert frame.stats["cancelled"] is True and frame.stats["tiles"] == frame.stats["tiles_total"]
    assert not frame.outline.any() and frame.lit is None
    assert render_frame(scene, RenderOptions(threads=THREADS)).outline.any()  # uncancelled: outlined


def test_a_frame_cancelled_before_its_tiles_shows_nothing_of_the_frame_before(tmp_path):
    """Buffers past the BlockCache's smallest block reuse the blocks the frame before freed: a
    frame cancelled before any tile shows only empty pixels, none of that frame."""
    from celhair._core import render as core

    scene = _scene(tmp_path, (512, 288))
    before = render_frame(scene, RenderOptions(threads=THREADS, outlines=False))
    assert (before.alpha > 0).any() and (before.material >= 0).any()
    del before
    token = core.CancelToken()
    token.cancel()
    frame = render_frame(scene, RenderOptions(threads=THREADS), cancel=token)
    assert not frame.beauty.any() and not frame.ids.any() and not frame.intensity.any()
    assert (frame.material == -1).all() and not np.isfinite(frame.depth).any()
