"""HID events: what the reader threads put on the queue, what session files record.

An event keeps the raw report bytes beside the decoded state, so a recorded
session can be re-decoded by newer parsing code and replays exactly.
"""

from __future__ import annotations

import dataclasses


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
    def from_json(cls, data: dict) -> HidEvent:
        return cls(
            float(data["t"]),
            str(data["device"]),
            bytes.fromhex(data.get("report", "")),
            bool(data.get("unplugged", False)),
        )
