"""HID report parsing per layout (byte fixtures from the layouts' specification), the
reader thread over a fake transport replaying recorded bytes, unplug mid-stroke."""

from __future__ import annotations

import queue
from pathlib import Path

import numpy as np
import pytest

from celhair.tracking.calibration import Calibration
from celhair.tracking.capture import Capture, CaptureParams
from celhair.tracking.hid_devices import (
    KNOWN_DEVICES,
    DeviceState,
    Report,
    parse_3d_mouse,
    parse_pedal,
)
from celhair.tracking.hid_events import HidEvent
from celhair.tracking.hid_reader import (
    HidReader,
    ReplayTransport,
    describe_devices,
    known_attached,
    udev_rule,
)
from celhair.tracking.synthetic_source import SyntheticSource

FIXTURES = Path(__file__).parent / "fixtures"
PEDAL, NAVIGATOR, WIRELESS = "05f3:00ff", "046d:c626", "256f:c62e"


def load_fixture(name: str) -> list[tuple[float, bytes]]:
    out = []
    for line in (FIXTURES / name).read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            t, *hexbytes = line.split()
            out.append((float(t), bytes.fromhex("".join(hexbytes))))
    return out


def test_issue_example_report():
    assert parse_3d_mouse(bytes.fromhex("01 76 00 00 00 FA FF")) == Report(translation=(118, 0, -6))


def test_split_layout_reports():
    reports = [r for _, r in load_fixture("spacenavigator.hex")]
    assert parse_3d_mouse(reports[1]) == Report(rotation=(-350, 350, 0))
    assert parse_3d_mouse(reports[2]) == Report(buttons=1)
    state = DeviceState(KNOWN_DEVICES[NAVIGATOR])
    pressed = [state.update(r) for r in reports]
    assert pressed[2] == (1, 0) and pressed[4] == (0, 1)
    assert state.translation == (0, 0, 0) and state.rotation == (-350, 350, 0)
    np.testing.assert_allclose(state.motion(), [0, 0, 0, -1, 1, 0])


def test_combined_layout_reports():
    reports = [r for _, r in load_fixture("spacemouse_wireless.hex")]
    assert parse_3d_mouse(reports[0]) == Report(translation=(350, -350, 0), rotation=(10, -10, 1))
    state = DeviceState(KNOWN_DEVICES[WIRELESS])
    assert [state.update(r) for r in reports] == [(0, 0), (2, 0), (0, 2)]


def test_pedal_reports():
    assert parse_pedal(bytes([0x01, 0x00])).buttons == 1
    assert parse_pedal(bytes([0x06, 0x00])).buttons == 6  # middle + right
    assert parse_pedal(bytes([0x00, 0x01])).buttons == 256  # the second byte is the high byte
    state = DeviceState(KNOWN_DEVICES[PEDAL])
    state.update(bytes([2, 0]))
    assert state.drawing  # middle draws
    state.update(bytes([4, 0]))
    assert not state.drawing


def test_every_table_device_parses_its_layout():
    assert {m.layout for m in KNOWN_DEVICES.values()} == {"pedal", "split", "combined"}
    assert {"046d:c626", "256f:c635", "256f:c62e", "256f:c632", "256f:c633", "256f:c652", "05f3:00ff"} == set(
        KNOWN_DEVICES
    )
    for model in KNOWN_DEVICES.values():
        state = DeviceState(model)
        down = bytes([1, 0]) if model.layout == "pedal" else bytes([3, 1, 0])
        assert state.update(down) == (1, 0) and state.drawing


def test_unknown_report_ids_change_nothing():
    assert parse_3d_mouse(bytes([7, 1, 2, 3])) == Report()
    assert parse_3d_mouse(b"") == Report()


def test_reader_thread_replays_reports_then_reports_unplug():
    events: queue.Queue = queue.Queue()
    lines: list[str] = []
    reports = [r for _, r in load_fixture("pedal_stroke.hex")]
    transport = ReplayTransport(reports, unplug_after=True)
    clock = iter(np.arange(100) * 0.1)
    reader = HidReader(
        transport,
        KNOWN_DEVICES[PEDAL],
        events,
        clock=lambda: float(next(clock)),
        timeout_ms=5,
        say=lines.append,
    )
    reader.start()
    reader.join(5)
    assert not reader.is_alive() and reader.unplugged and transport.closed
    got = [events.get_nowait() for _ in range(events.qsize())]
    assert [e.report for e in got[:-1]] == reports
    assert got[-1].unplugged and len(lines) == 1 and "unplugged" in lines[0]


def test_reader_stops_on_request_while_idle():
    reader = HidReader(ReplayTransport([]), KNOWN_DEVICES[PEDAL], queue.Queue(), timeout_ms=5, say=print)
    reader.start()
    reader.stop()
    assert not reader.is_alive()


def _capture(devices=(PEDAL,)) -> Capture:
    return Capture(Calibration(np.eye(4)), np.eye(4), CaptureParams(), devices=devices, say=lambda _: None)


def test_pedal_draws_a_stroke_and_right_pedal_undoes_it():
    source = SyntheticSource()
    capture = _capture()
    events = [HidEvent(t, PEDAL, r) for t, r in load_fixture("pedal_stroke.hex")]
    pending = list(events)
    counts = []
    for frame in source:
        now = [e for e in pending if e.time <= frame.time]
        pending = [e for e in pending if e.time > frame.time]
        capture.step(frame, now)
        counts.append(len(capture.strokes))
    # the stroke ends at the pedal's release (frame 54 at 30 fps), then the undo removes it
    assert counts[53] == 0 and counts[55] == 1 and counts[-1] == 0
    assert capture.end() == []


def test_unplug_mid_stroke_keeps_the_stroke():
    source = SyntheticSource()
    capture = _capture()
    down, unplug = HidEvent(0.3, PEDAL, bytes([1, 0])), HidEvent(1.5, PEDAL, b"", unplugged=True)
    for frame in source:
        events = [e for e in (down, unplug) if frame.time - 1 / 30 < e.time <= frame.time]
        capture.step(frame, events)
    strokes = capture.end()
    assert len(strokes) == 1 and capture.mode == "stopped"
    s = strokes[0]
    assert s.start_frame == 9 and s.end_frame <= 45 and len(s) >= 5


def test_describe_and_known_attached_from_enumeration_dicts():
    devices = [
        {
            "vendor_id": 0x05F3,
            "product_id": 0x00FF,
            "path": b"/dev/hidraw3",
            "product_string": "FootPedal",
            "manufacturer_string": "VEC",
        },
        {"vendor_id": 0x05F3, "product_id": 0x00FF, "path": b"/dev/hidraw4"},  # a second interface
        {"vendor_id": 0x1234, "product_id": 0x0001, "path": b"/dev/hidraw5"},
    ]
    lines = describe_devices(devices)
    assert lines[0].startswith("05F3:00FF") and "Infinity IN-USB-2 foot pedal" in lines[0]
    assert "[" not in lines[2]
    assert [m.key for _, m in known_attached(devices)] == [PEDAL]


def test_udev_rule_names_the_device():
    rule = udev_rule(KNOWN_DEVICES["256f:c635"])
    assert 'ATTRS{idVendor}=="256f"' in rule and 'ATTRS{idProduct}=="c635"' in rule and "uaccess" in rule


def test_permission_error_prints_the_udev_rule(monkeypatch):
    import hid

    from celhair.errors import CelHairError
    from celhair.tracking.hid_reader import HidapiTransport

    class Refusing:
        def open_path(self, path):
            raise OSError("open failed")

    monkeypatch.setattr(hid, "device", Refusing)
    with pytest.raises(CelHairError, match="udevadm") as err:
        HidapiTransport({"path": b"/dev/hidraw9"}, KNOWN_DEVICES[PEDAL])
    assert "/dev/hidraw9" in str(err.value) and "\n" not in str(err.value)


def test_list_devices_runs_without_devices():
    from tests.conftest import run_cli

    result = run_cli("track", "--list-devices")
    assert result.code == 0 and "known devices:" in result.out and "05F3:00FF" in result.out


def test_keyboard_keys_drive_strokes_through_a_pipe():
    import os

    from celhair.tracking.keyboard import KeyboardReader

    read_fd, write_fd = os.pipe()
    events: queue.Queue = queue.Queue()
    reader = KeyboardReader(events, clock=lambda: 0.0, fd=read_fd)
    reader.start()
    os.write(write_fd, b" xU")
    os.close(write_fd)
    reader.join(5)
    os.close(read_fd)
    got = [events.get_nowait().report for _ in range(events.qsize())]
    assert got == [b" ", b"u"]  # unknown keys are ignored, case folded
    capture = Capture(Calibration(np.eye(4)), np.eye(4), CaptureParams(), keyboard=True, say=lambda _: None)
    assert capture.mode == "keyboard"
    frames = list(SyntheticSource())
    for frame in frames[:20]:
        capture.step(frame, [HidEvent(frame.time, "keyboard", b" ")] if frame.index == 8 else [])
    for frame in frames[20:40]:
        capture.step(frame, [HidEvent(frame.time, "keyboard", b" ")] if frame.index == 30 else [])
    assert len(capture.strokes) == 1 and capture.strokes[0].start_frame == 8


def test_3d_mouse_motion_nudges_the_calibration():
    nudged = Calibration(np.eye(4)).nudged(np.array([1.0, 0, 0, 0, 0, 0]), 0.5)
    np.testing.assert_allclose(nudged.matrix[3, :3], [0.025, 0, 0])  # 0.05 m/s for 0.5 s
    turned = Calibration(np.eye(4)).nudged(np.array([0, 0, 0, 0, 0, 1.0]), 1.0)
    assert np.degrees(np.arctan2(turned.matrix[0, 1], turned.matrix[0, 0])) == pytest.approx(np.degrees(0.5))
    capture = _capture(devices=(WIRELESS,))
    frames = list(SyntheticSource(frames=11))
    push = HidEvent(0.0, WIRELESS, bytes.fromhex("01 5e 01 00 00 00 00 00 00 00 00 00 00"))  # tx = +350
    for frame in frames:
        capture.step(frame, [push] if frame.index == 0 else [])
    np.testing.assert_allclose(capture.calibration.matrix[3, :3], [0.05 * 10 / 30, 0, 0], atol=1e-12)
