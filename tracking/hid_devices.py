"""Known HID devices and their input reports, decoded by pure functions.

======================================  =========  ===========  ======================================
device                                  VID:PID    layout       reports
======================================  =========  ===========  ======================================
Infinity IN-USB-2 foot pedal            05F3:00FF  ``pedal``    2-byte little-endian bitmask, no report
                                                                id: left 1, middle 2, right 4
3Dconnexion SpaceNavigator              046D:C626  ``split``    1: tx ty tz, 2: rx ry rz, 3: buttons
3Dconnexion SpaceMouse Compact          256F:C635  ``split``
3Dconnexion SpaceMouse Wireless         256F:C62E  ``combined`` 1: tx ty tz rx ry rz, 3: buttons
3Dconnexion SpaceMouse Pro              256F:C632  ``combined``
3Dconnexion SpaceMouse Enterprise       256F:C633  ``combined``
3Dconnexion Universal Receiver          256F:C652  ``combined``
======================================  =========  ===========  ======================================

Axes are little-endian int16 after the report id, about +-350 at full
deflection; report 3 is the button bitmask (little-endian, bit 0 = button 1).
A report 1 long enough for six axes is read as six whatever the table says
(models of one family differ by firmware).

Example: ``01 76 00 00 00 FA FF`` is report 1 with tx = 118, ty = 0, tz = -6.

How the buttons drive tracking: a pedal's left or middle, or a 3D mouse's
button 1, held down draws a stroke; the pedal's right or the mouse's button 2
pressed undoes the last stroke of the session.
"""

from __future__ import annotations

import dataclasses

import numpy as np

PEDAL, SPLIT, COMBINED = "pedal", "split", "combined"
AXIS_RANGE = 350.0


@dataclasses.dataclass(frozen=True)
class DeviceModel:
    """One row of the device table."""

    vendor_id: int
    product_id: int
    name: str
    layout: str
    draw_mask: int  # buttons that draw while held
    undo_mask: int  # buttons that undo the last stroke when pressed

    @property
    def key(self) -> str:
        return device_key(self.vendor_id, self.product_id)

    @property
    def is_mouse(self) -> bool:
        return self.layout != PEDAL


def device_key(vendor_id: int, product_id: int) -> str:
    return f"{vendor_id:04x}:{product_id:04x}"


_MODELS = (
    DeviceModel(0x05F3, 0x00FF, "Infinity IN-USB-2 foot pedal", PEDAL, draw_mask=0b011, undo_mask=0b100),
    DeviceModel(0x046D, 0xC626, "3Dconnexion SpaceNavigator", SPLIT, draw_mask=0b01, undo_mask=0b10),
    DeviceModel(0x256F, 0xC635, "3Dconnexion SpaceMouse Compact", SPLIT, draw_mask=0b01, undo_mask=0b10),
    DeviceModel(0x256F, 0xC62E, "3Dconnexion SpaceMouse Wireless", COMBINED, draw_mask=0b01, undo_mask=0b10),
    DeviceModel(0x256F, 0xC632, "3Dconnexion SpaceMouse Pro", COMBINED, draw_mask=0b01, undo_mask=0b10),
    DeviceModel(
        0x256F, 0xC633, "3Dconnexion SpaceMouse Enterprise", COMBINED, draw_mask=0b01, undo_mask=0b10
    ),
    DeviceModel(0x256F, 0xC652, "3Dconnexion Universal Receiver", COMBINED, draw_mask=0b01, undo_mask=0b10),
)
KNOWN_DEVICES: dict[str, DeviceModel] = {m.key: m for m in _MODELS}


@dataclasses.dataclass(frozen=True)
class Report:
    """What one report says. Fields a report does not carry are None."""

    translation: tuple[int, int, int] | None = None  # tx, ty, tz
    rotation: tuple[int, int, int] | None = None  # rx, ry, rz
    buttons: int | None = None


def _int16s(data: bytes, count: int) -> tuple[int, ...]:
    return tuple(int(v) for v in np.frombuffer(bytes(data[: 2 * count]), dtype="<i2"))


def parse_pedal(report: bytes) -> Report:
    """An Infinity pedal report: the first two bytes as a little-endian bitmask."""
    data = bytes(report) + b"\0\0"
    return Report(buttons=data[0] | (data[1] << 8))


def parse_3d_mouse(report: bytes) -> Report:
    """A 3D mouse report (report id first): axes from report 1 (and 2), buttons from 3."""
    data = bytes(report)
    if not data:
        return Report()
    rid, body = data[0], data[1:]
    if rid == 1 and len(body) >= 12:
        values = _int16s(body, 6)
        return Report(translation=values[:3], rotation=values[3:])
    if rid == 1 and len(body) >= 6:
        return Report(translation=_int16s(body, 3))
    if rid == 2 and len(body) >= 6:
        return Report(rotation=_int16s(body, 3))
    if rid == 3:
        return Report(buttons=int.from_bytes(body[:4], "little") if body else 0)
    return Report()


def parse_report(model: DeviceModel, report: bytes) -> Report:
    """Decode one report of a known device."""
    return parse_pedal(report) if model.layout == PEDAL else parse_3d_mouse(report)


@dataclasses.dataclass
class DeviceState:
    """A device's state as its reports build it up: buttons held and the last motion."""

    model: DeviceModel
    buttons: int = 0
    translation: tuple[int, int, int] = (0, 0, 0)
    rotation: tuple[int, int, int] = (0, 0, 0)

    def update(self, report: bytes) -> tuple[int, int]:
        """Apply a report; return the (pressed, released) button masks it caused."""
        r = parse_report(self.model, report)
        if r.translation is not None:
            self.translation = r.translation
        if r.rotation is not None:
            self.rotation = r.rotation
        if r.buttons is None:
            return 0, 0
        pressed = r.buttons & ~self.buttons
        released = self.buttons & ~r.buttons
        self.buttons = r.buttons
        return pressed, released

    @property
    def drawing(self) -> bool:
        return bool(self.buttons & self.model.draw_mask)

    def motion(self) -> np.ndarray:
        """(6,) translation and rotation deflection, each in [-1, 1]."""
        return np.clip(
            np.array([*self.translation, *self.rotation], dtype=np.float64) / AXIS_RANGE, -1.0, 1.0
        )
