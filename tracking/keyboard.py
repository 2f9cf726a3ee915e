"""Keyboard keys as the stroke trigger when no pedal or 3D mouse is attached.

Reads single keys from an interactive terminal (cbreak mode, restored on stop)
in a thread, as ``HidEvent(device="keyboard", report=b" ")``: space starts and
ends a stroke, ``u`` undoes the last one, ``q`` quits.
"""

from __future__ import annotations

import os
import queue
import select
import sys
import threading
import time
from collections.abc import Callable

from celhair.tracking.hid_events import HidEvent

KEYS = (b" ", b"u", b"q")


class KeyboardReader(threading.Thread):
    """Puts key events on the queue; ``fd`` is a terminal (or a pipe, in tests)."""

    def __init__(
        self, events: queue.Queue, clock: Callable[[], float] = time.monotonic, fd: int | None = None
    ) -> None:
        super().__init__(name="keyboard", daemon=True)
        self.events = events
        self.clock = clock
        self.fd = sys.stdin.fileno() if fd is None else fd
        self._stopping = threading.Event()
        self._saved = None

    def run(self) -> None:
        if os.isatty(self.fd):
            import termios
            import tty

            self._saved = termios.tcgetattr(self.fd)
            tty.setcbreak(self.fd)
        try:
            while not self._stopping.is_set():
                ready, _, _ = select.select([self.fd], [], [], 0.05)
                if not ready:
                    continue
                key = os.read(self.fd, 1)
                if not key:
                    return
                if key.lower() in KEYS:
                    self.events.put(HidEvent(self.clock(), "keyboard", key.lower()))
        finally:
            if self._saved is not None:
                import termios

                termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)

    def stop(self, timeout: float = 1.0) -> None:
        self._stopping.set()
        self.join(timeout)
