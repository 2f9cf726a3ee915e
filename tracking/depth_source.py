"""The one interface every depth source offers, and ``open_source`` for the CLI's
``--source`` argument.

A source is an iterable of :class:`~celhair.tracking.depth_frame.DepthFrame` with
``intrinsics``, a ``name`` and ``close()``. Sources that replay a capture also
carry the HID events recorded with it (``events``); live sources have none and
HID devices are read beside them.

``--source`` forms::

    seq:DIR              16-bit PNG / EXR frames in DIR (image_sequence.py)
    realsense            the first attached Intel RealSense camera (realsense_source.py)
    realsense:FILE.bag   a RealSense recording
    session:FILE         a celhair session file: frames and HID events (session_file.py)
    kinect / kinect:N    a Kinect v1 through libfreenect (kinect_source.py)
    synthetic            two fingertips on scripted paths (synthetic_source.py)
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Protocol

from celhair.errors import CelHairError
from celhair.tracking.depth_frame import DepthFrame, Intrinsics
from celhair.tracking.hid_events import HidEvent

SOURCE_FORMS = "seq:DIR, realsense, realsense:FILE.bag, session:FILE, kinect or synthetic"


class DepthSource(Protocol):
    """Frames of depth in metres with timestamps and intrinsics."""

    name: str
    intrinsics: Intrinsics
    live: bool
    events: list[HidEvent]  # recorded HID events (replays); empty for live sources

    def __iter__(self) -> Iterator[DepthFrame]: ...

    def close(self) -> None: ...


def open_source(spec: str, *, intrinsics_file: str | None = None) -> DepthSource:
    """Open the depth source named by a ``--source`` argument."""
    kind, _, arg = spec.partition(":")
    if kind == "seq":
        from celhair.tracking.image_sequence import ImageSequenceSource

        if not arg:
            raise CelHairError("seq: needs a folder", fix="write --source seq:DIR")
        return ImageSequenceSource(Path(arg), sidecar=intrinsics_file)
    if kind == "realsense":
        from celhair.tracking.realsense_source import RealSenseSource

        return RealSenseSource(arg or None)
    if kind == "session":
        from celhair.tracking.session_file import SessionSource

        if not arg:
            raise CelHairError("session: needs a file", fix="write --source session:FILE")
        return SessionSource(Path(arg))
    if kind == "kinect":
        from celhair.tracking.kinect_source import KinectSource

        if arg and not arg.isdigit():
            raise CelHairError(f"kinect:{arg} is not a device index", fix="write --source kinect or kinect:1")
        return KinectSource(int(arg or 0))
    if kind == "synthetic":
        from celhair.tracking.synthetic_source import SyntheticSource

        return SyntheticSource()
    raise CelHairError(f"unknown depth source {spec!r}", fix=f"use {SOURCE_FORMS}")
