"""The editor's garbage collection waits for the user's pauses (editor/gc_pacing.py): the
oldest generation is never due on its own while a window is open, a full collection runs
once the viewport has been still for IDLE_MS (each change postpones it, up to LONGEST_MS),
and closing the last window gives the collector back its own thresholds."""

from __future__ import annotations

import gc
import time

import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

from celhair.editor import gc_pacing  # noqa: E402
from celhair.editor.gc_pacing import CollectorPacing  # noqa: E402


@pytest.fixture
def fast(monkeypatch):
    monkeypatch.setattr(gc_pacing, "IDLE_MS", 60)
    monkeypatch.setattr(gc_pacing, "LONGEST_MS", 400)


def test_the_oldest_generation_waits_while_open_and_is_restored_after(qtbot):
    before = gc.get_threshold()
    first, second = CollectorPacing(), CollectorPacing()
    assert gc.get_threshold() == (before[0], before[1], gc_pacing.DEFERRED_THRESHOLD)
    assert gc.get_freeze_count() > 0  # what the window opened with is not walked again
    first.stop()
    assert gc.get_threshold()[2] == gc_pacing.DEFERRED_THRESHOLD  # another window is still open
    second.stop()
    second.stop()  # twice is harmless
    assert gc.get_threshold() == before and gc.get_freeze_count() == 0


def test_a_pause_collects_and_changes_postpone_it(qtbot, fast):
    pacing = CollectorPacing()
    try:
        pacing.activity()
        deadline = time.monotonic() + 0.25  # changes every 20 ms: no pause of 60 ms
        while time.monotonic() < deadline:
            qtbot.wait(20)
            pacing.activity()
        assert pacing.collections == 0
        qtbot.waitUntil(lambda: pacing.collections == 1, timeout=2000)  # the pause
        qtbot.wait(150)
        assert pacing.collections == 1  # nothing changed since: no more
    finally:
        pacing.stop()


def test_unbroken_interaction_still_collects_after_the_longest_wait(qtbot, fast):
    pacing = CollectorPacing()
    try:
        pacing.activity()
        deadline = time.monotonic() + 0.6  # never a 60 ms pause, longer than LONGEST_MS
        while time.monotonic() < deadline and pacing.collections == 0:
            qtbot.wait(20)
            pacing.activity()
        assert pacing.collections == 1
    finally:
        pacing.stop()
