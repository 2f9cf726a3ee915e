"""Reading HID devices through hidapi (the PyPI package ``hidapi``, module ``hid``).

A :class:`HidReader` thread polls one device with a timeout and puts
:class:`~celhair.tracking.hid_events.HidEvent` objects on a queue, stamped with
the capture clock. An I/O error means the device was unplugged: the reader puts
one ``unplugged`` event, says so on one line and stops (the tracker keeps the
stroke in progress). When a device cannot be opened, the udev rule that grants
access is printed.

Transports: :class:`HidapiTransport` (a real device) and
:class:`ReplayTransport` (recorded report bytes, for tests and replays); both
have ``read(size, timeout_ms) -> bytes`` and ``close()``.

Beware: the unrelated PyPI package ``hid`` imports under the same name; celhair
needs ``hidapi`` (``hid.device`` and ``hid.enumerate``).
"""

from __future__ import annotations

import queue
import sys
import threading
import time
from collections.abc import Callable, Sequence

from celhair.errors import CelHairError
from celhair.tracking.hid_devices import KNOWN_DEVICES, DeviceModel, device_key
from celhair.tracking.hid_events import HidEvent

REPORT_SIZE = 64
POLL_TIMEOUT_MS = 50
UDEV_RULES_FILE = "/etc/udev/rules.d/70-celhair-hid.rules"


def _hid_module():
    try:
        import hid
    except ImportError:
        raise CelHairError(
            "the hidapi package is not installed", fix="pip install hidapi (not the unrelated package 'hid')"
        ) from None
    if not hasattr(hid, "device") or not hasattr(hid, "enumerate"):
        raise CelHairError(
            "the module 'hid' is the unrelated PyPI package 'hid', not hidapi",
            fix="pip uninstall hid && pip install hidapi",
        )
    return hid


def enumerate_devices() -> list[dict]:
    """Every HID device hidapi sees (dicts with vendor_id, product_id, path, product_string, ...)."""
    return list(_hid_module().enumerate())


def udev_rule(model: DeviceModel) -> str:
    """The udev rule line that lets the logged-in user open a device's hidraw node."""
    return (
        f'SUBSYSTEM=="hidraw", ATTRS{{idVendor}}=="{model.vendor_id:04x}", '
        f'ATTRS{{idProduct}}=="{model.product_id:04x}", MODE="0660", TAG+="uaccess"'
    )


def udev_hint(model: DeviceModel) -> str:
    return (
        f"add this line to {UDEV_RULES_FILE}, then run 'sudo udevadm control --reload-rules && "
        f"sudo udevadm trigger' and replug the device: {udev_rule(model)}"
    )


class HidapiTransport:
    """One opened hidapi device."""

    def __init__(self, info: dict, model: DeviceModel) -> None:
        hid = _hid_module()
        self.device = hid.device()
        try:
            self.device.open_path(info["path"])
        except OSError as exc:
            raise CelHairError(
                f"cannot open {model.name} ({exc}); most often a permission problem",
                file=info["path"].decode(errors="replace")
                if isinstance(info["path"], bytes)
                else str(info["path"]),
                fix=udev_hint(model),
            ) from None

    def read(self, size: int, timeout_ms: int) -> bytes:
        return bytes(self.device.read(size, timeout_ms))

    def close(self) -> None:
        self.device.close()


class ReplayTransport:
    """Replays recorded report bytes, then reports an unplug (or stays silent).

    ``reports`` is a sequence of report byte strings; each ``read`` returns the
    next one. With ``unplug_after``, the read after the last report raises
    OSError as hidapi does when the device goes away.
    """

    def __init__(self, reports: Sequence[bytes], *, unplug_after: bool = False) -> None:
        self.reports = list(reports)
        self.unplug_after = unplug_after
        self.closed = False

    def read(self, size: int, timeout_ms: int) -> bytes:
        if self.reports:
            return bytes(self.reports.pop(0))[:size]
        if self.unplug_after:
            raise OSError("read error")
        time.sleep(timeout_ms / 1000.0)
        return b""

    def close(self) -> None:
        self.closed = True


class HidReader(threading.Thread):
    """Polls a transport with a timeout; puts events on a queue until stopped or unplugged."""

    def __init__(
        self,
        transport,
        model: DeviceModel,
        events: queue.Queue,
        clock: Callable[[], float] = time.monotonic,
        *,
        timeout_ms: int = POLL_TIMEOUT_MS,
        say: Callable[[str], None] | None = None,
    ) -> None:
        super().__init__(name=f"hid-{model.key}", daemon=True)
        self.transport = transport
        self.model = model
        self.events = events
        self.clock = clock
        self.timeout_ms = timeout_ms
        self.say = say or (lambda line: print(line, file=sys.stderr))
        self._stopping = threading.Event()
        self.unplugged = False

    def run(self) -> None:
        try:
            while not self._stopping.is_set():
                try:
                    data = self.transport.read(REPORT_SIZE, self.timeout_ms)
                except OSError:
                    self.unplugged = True
                    self.events.put(HidEvent(self.clock(), self.model.key, b"", unplugged=True))
                    self.say(
                        f"celhair track: {self.model.name} was unplugged; the stroke in progress is kept, "
                        "plug it back in and restart to use it again"
                    )
                    return
                if data:
                    self.events.put(HidEvent(self.clock(), self.model.key, bytes(data)))
        finally:
            self.transport.close()

    def stop(self, timeout: float = 1.0) -> None:
        self._stopping.set()
        self.join(timeout)


def known_attached(devices: list[dict] | None = None) -> list[tuple[dict, DeviceModel]]:
    """Attached devices that the table knows, one entry per device (its first interface)."""
    seen: set[str] = set()
    out = []
    for info in enumerate_devices() if devices is None else devices:
        key = device_key(int(info.get("vendor_id", 0)), int(info.get("product_id", 0)))
        model = KNOWN_DEVICES.get(key)
        if model is None or key in seen:
            continue
        seen.add(key)
        out.append((info, model))
    return out


def describe_devices(devices: list[dict]) -> list[str]:
    """One line per HID device for ``--list-devices``; known ones name their layout."""
    lines = []
    for info in devices:
        key = device_key(int(info.get("vendor_id", 0)), int(info.get("product_id", 0)))
        model = KNOWN_DEVICES.get(key)
        product = info.get("product_string") or "?"
        maker = info.get("manufacturer_string") or "?"
        path = info.get("path", b"")
        path = path.decode(errors="replace") if isinstance(path, bytes) else str(path)
        known = f"  [{model.name}, {model.layout} reports]" if model else ""
        lines.append(f"{key.upper()}  {maker} {product}  {path}{known}")
    return lines


def open_known_devices(events: queue.Queue, say: Callable[[str], None]) -> list[HidReader]:
    """Started readers, feeding ``events``, for every attached known device (pedal, 3D
    mouse); none when hidapi finds nothing. A device that cannot be opened is named
    with its fix (the udev rule) and skipped."""
    readers = []
    for info, model in known_attached():
        try:
            transport = HidapiTransport(info, model)
        except CelHairError as exc:
            say(f"celhair track: {exc}")
            continue
        say(f"celhair track: using {model.name}")
        reader = HidReader(transport, model, events, say=say)
        reader.start()
        readers.append(reader)
    return readers
