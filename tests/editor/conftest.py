"""Fixtures of the editor tests."""

from __future__ import annotations

import pytest

from celhair.tracking.hid_events import HidEvent
from celhair.tracking.session_file import SessionWriter
from celhair.tracking.synthetic_source import SyntheticSource

PEDAL = "05f3:00ff"


@pytest.fixture(scope="session")
def pedal_session(tmp_path_factory):
    """Synthetic frames recorded with two pedal presses (0.4-1.2 s and 1.6-2.5 s)."""
    path = tmp_path_factory.mktemp("session") / "pedal.session.zip"
    source = SyntheticSource(noise=0.0005, holes=0.01, seed=5)
    writer = SessionWriter(path, source.intrinsics, source.name)
    writer.add_device(PEDAL)
    for frame in source:
        writer.add_frame(frame)
    for t, b in ((0.4, 1), (1.2, 0), (1.6, 1), (2.5, 0)):
        writer.add_event(HidEvent(t, PEDAL, bytes([b, 0])))
    return writer.close()
