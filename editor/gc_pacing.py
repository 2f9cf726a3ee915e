"""Python's garbage collection paced to the user's pauses while an editor window is open.

The cyclic collector's oldest generation walks every tracked object: with a USD stage, Qt and
numpy loaded that is 20-50 ms, on whichever thread allocates when it comes due (the UI thread,
or the render worker holding the GIL). It came due while the user orbited the full head: about
one run in three showed a 40-76 ms stall of the event loop (the UI thread's budget is 30 ms).
While a window is open the objects it opened with are frozen (never walked again), the young
generations stay Python's, and the full collection runs when the viewport has been still for
``IDLE_MS``, or after ``LONGEST_MS`` of unbroken interaction at the latest, so cycles are still
collected.
"""

from __future__ import annotations

import gc

from PySide6.QtCore import QObject, QTimer

IDLE_MS = 1000  # the viewport still this long: collect
LONGEST_MS = 30_000  # interaction this long without a pause: collect anyway
DEFERRED_THRESHOLD = 1_000_000  # gc's oldest-generation threshold while paced: never due on its own

_open = 0  # windows pacing the collector (the thresholds are the process's)
_saved: tuple[int, int, int] | None = None


class CollectorPacing(QObject):
    """One window's share of the pacing: ``activity()`` on every change; ``stop()`` on close
    gives the collector back its own thresholds once the last window is closed."""

    def __init__(self, parent: QObject | None = None) -> None:
        global _open, _saved
        super().__init__(parent)
        if _open == 0:
            _saved = gc.get_threshold()
            gc.collect()
            gc.freeze()
            gc.set_threshold(_saved[0], _saved[1], DEFERRED_THRESHOLD)
        _open += 1
        self._active = True
        self.collections = 0  # full collections this window ran (for tests)
        self._idle = QTimer(self)
        self._idle.setSingleShot(True)
        self._idle.timeout.connect(self.collect)
        self._longest = QTimer(self)
        self._longest.setSingleShot(True)
        self._longest.timeout.connect(self.collect)

    def activity(self) -> None:
        """Something changed: the full collection waits for the next pause."""
        if not self._active:
            return
        self._idle.start(IDLE_MS)
        if not self._longest.isActive():
            self._longest.start(LONGEST_MS)

    def collect(self) -> None:
        self._idle.stop()
        self._longest.stop()
        if self._active:
            gc.collect()
            self.collections += 1

    def stop(self) -> None:
        global _open, _saved
        if not self._active:
            return
        self._active = False
        self._idle.stop()
        self._longest.stop()
        _open -= 1
        if _open == 0 and _saved is not None:
            gc.unfreeze()
            gc.set_threshold(*_saved)
            _saved = None
