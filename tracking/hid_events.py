"""HID events: what the reader threads put on the queue, what session files record.

An event keeps the raw report bytes beside the decoded state, so a recorded
session can be re-decoded by newer parsing code and replays exactly.
"""

from __future__ import annotations

import dataclasses

from celhair.errors import CelHairError
from celhair.json_values import number, obj, text


@dataclasses.dataclass(frozen=True)
class HidEvent:
    """One input report (or an unplug) from a HID device.

    Attributes
    ----------
    time : float
        Seconds on the capture's clock (the depth frames' clock).
    device : str
        Key of the device in :data:`celhair.tracking.hid_devices.KNOWN_DEVICES`
        (``"05f3:00ff"``), or ``"keyboard"``.
    report : bytes
        The report as read, report id first where the device sends one; empty
        for an unplug.
    unplugged : bool
        The device went away (the reader got an I/O error).
    """

    time: float
    device: str
    report: bytes = b""
    unplugged: bool = False

    def to_json(self) -> dict:
        return {
            "t": self.time,
            "device": self.device,
            "report": self.report.hex(),
            "unplugged": self.unplugged,
        }

    @classmethod
    def from_json(cls, data: object, where: str = "event", file=None) -> HidEvent:
        """An event as :meth:`to_json` wrote it; anything else is a one-line error."""
        data = obj(data, where, file, optional=False)
        report = text(data.get("report"), f"{where}.report", file)
        try:
            raw = bytes.fromhex(report)
        except ValueError:
            raise CelHairError(
                f"{where}.report is not hex bytes ({report[:20]!r})",
                file=file,
                fix="record the session again",
            ) from None
        unplugged = data.get("unplugged", False)
        if not isinstance(unplugged, bool):
            raise CelHairError(f"{where}.unplugged is not true or false", file=file, fix="record it again")
        device = text(data.get("device"), f"{where}.device", file)
        if not device:
            raise CelHairError(f"{where} names no device", file=file, fix="record the session again")
        return cls(number(data.get("t"), f"{where}.t", file), device, raw, unplugged)
