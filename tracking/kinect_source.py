"""Depth frames from a Microsoft Kinect (v1, the paper's sensor) through Debian's
``libfreenect0.5``: its sync C API (``libfreenect_sync``) called through ctypes.

``freenect_sync_get_depth(&data, &timestamp, index, FREENECT_DEPTH_MM)`` returns
one 640x480 frame of uint16 millimetres (0 where the sensor saw nothing),
converted here to metres. The library has no intrinsics call; the Kinect v1
depth camera's nominal ones are used (``KINECT_INTRINSICS``). Timestamps are the device's
60 MHz ticks, unwrapped and turned into seconds. With the library missing or no
Kinect plugged in, opening raises one CelHairError; nothing else needs it.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import sys
from collections.abc import Iterator

import numpy as np

from celhair.errors import CelHairError
from celhair.tracking.depth_frame import DepthFrame, Intrinsics

LIBRARY = "libfreenect_sync.so.0.5"
FREENECT_DEPTH_MM = 5
WIDTH, HEIGHT = 640, 480
KINECT_INTRINSICS = Intrinsics(WIDTH, HEIGHT, 585.0, 585.0, 319.5, 239.5)
TICKS_PER_SECOND = 60e6
INSTALL_FIX = "sudo apt-get install libfreenect0.5 (Debian's libfreenect)"


def load_library() -> ctypes.CDLL:
    """libfreenect_sync, or a CelHairError saying how to install it."""
    name = ctypes.util.find_library("freenect_sync") or LIBRARY
    try:
        lib = ctypes.CDLL(name)
    except OSError:
        raise CelHairError(
            "libfreenect_sync is not installed, so a Kinect cannot be read", fix=INSTALL_FIX
        ) from None
    lib.freenect_sync_get_depth.argtypes = [
        ctypes.POINTER(ctypes.c_void_p),
        ctypes.POINTER(ctypes.c_uint32),
        ctypes.c_int,
        ctypes.c_int,
    ]
    lib.freenect_sync_get_depth.restype = ctypes.c_int
    lib.freenect_sync_stop.argtypes = []
    lib.freenect_sync_stop.restype = None
    return lib


@contextlib.contextmanager
def _quiet_library() -> Iterator[None]:
    """libfreenect prints its own lines (stdout and stderr) on a missing device; the user
    gets ours only."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            os.dup2(null.fileno(), 2)
            yield
    finally:
        for fd, copy in zip((1, 2), saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)


class KinectSource:
    """Live frames of the Kinect number ``index`` (``kinect`` or ``kinect:N``)."""

    live = True

    def __init__(self, index: int = 0, intrinsics: Intrinsics | None = None) -> None:
        self._lib = load_library()
        self.index = int(index)
        self.intrinsics = intrinsics or KINECT_INTRINSICS
        self.name = f"kinect:{self.index}"
        self.events = []
        self._first = self._grab()  # fails here, at open, when no Kinect answers
        if self._first is None:
            self._lib.freenect_sync_stop()
            raise CelHairError(
                f"no Kinect found (device index {self.index})",
                fix="plug in a Kinect v1 with its power adapter, or use --source seq:DIR / session:FILE",
            )
        self._last_ticks = None
        self._seconds = 0.0

    def _grab(self) -> tuple[np.ndarray, int] | None:
        data, ticks = ctypes.c_void_p(), ctypes.c_uint32()
        with _quiet_library():
            status = self._lib.freenect_sync_get_depth(
                ctypes.byref(data), ctypes.byref(ticks), self.index, FREENECT_DEPTH_MM
            )
        if status != 0 or not data.value:
            return None
        raw = np.ctypeslib.as_array(ctypes.cast(data, ctypes.POINTER(ctypes.c_uint16)), (HEIGHT, WIDTH))
        return raw.astype(np.float32) * np.float32(0.001), int(ticks.value)

    def _time(self, ticks: int) -> float:
        if self._last_ticks is not None:
            self._seconds += ((ticks - self._last_ticks) % (1 << 32)) / TICKS_PER_SECOND
        self._last_ticks = ticks
        return self._seconds

    def __iter__(self) -> Iterator[DepthFrame]:
        index = 0
        grabbed, self._first = self._first, None
        while True:
            if grabbed is None:
                grabbed = self._grab()
                if grabbed is None:
                    return  # unplugged
            depth, ticks = grabbed
            yield DepthFrame(depth, self._time(ticks), self.intrinsics, index)
            index += 1
            grabbed = None

    def close(self) -> None:
        self._lib.freenect_sync_stop()
