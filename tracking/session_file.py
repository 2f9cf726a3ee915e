"""Session files: depth frames and HID events with timestamps, recorded once and
replayed deterministically (re-run a capture with new thresholds).

A session file is a zip archive (any name; ``.session.zip`` by convention):

* ``session.json`` -- ``{"version": 1, "intrinsics": {...}, "frames": [{"index",
  "time"}], "events": [{"t", "device", "report" (hex), "unplugged"}],
  "devices": ["05f3:00ff", ...], "source": "..."}``
* ``frames/000000.npy`` ... -- one uint16 (H, W) array per frame: depth in units of
  ``depth_unit`` (0.125 mm, as the SR305 delivers; up to 8.19 m), 0 = no data.

Frames are streamed into the archive as they arrive and read back one at a time,
so long captures need no memory for all their frames; they are stored
uncompressed (600 kB a 640x480 frame), since deflating noisy depth costs more
time per frame than a 90 fps sensor leaves. ``add_frame`` returns the
frame as stored (quantised), and the tracker processes that, so a replay
reproduces a live run exactly.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path
from tokenize import TokenError

import numpy as np

from celhair.errors import CelHairError
from celhair.fileio import _temp_beside, prepare_output_folder, remove_stale_temps, rename_into_place
from celhair.json_values import index, items, number, obj, objects, parse_json, text
from celhair.tracking.depth_frame import DepthFrame, Intrinsics
from celhair.tracking.hid_events import HidEvent

VERSION = 1
DEPTH_UNIT = 0.000125  # metres per stored unit


class SessionWriter:
    """Records frames and events into a session file, renamed into place on close."""

    def __init__(self, target: str | os.PathLike[str], intrinsics: Intrinsics, source: str = "") -> None:
        self.target = Path(target)
        prepare_output_folder(self.target)
        remove_stale_temps(self.target)
        self.temp = _temp_beside(self.target)
        self.zip = zipfile.ZipFile(self.temp, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1)
        self.meta = {
            "version": VERSION,
            "intrinsics": intrinsics.to_json(),
            "depth_unit": DEPTH_UNIT,
            "frames": [],
            "events": [],
            "devices": [],
            "source": source,
        }

    def add_device(self, key: str) -> None:
        if key not in self.meta["devices"]:
            self.meta["devices"].append(key)

    def add_event(self, event: HidEvent) -> None:
        self.meta["events"].append(event.to_json())

    def add_frame(self, frame: DepthFrame) -> DepthFrame:
        """Store a frame; return it as stored (depth quantised to the session's unit)."""
        d = np.nan_to_num(frame.depth, nan=0.0, posinf=0.0, neginf=0.0)
        units = np.round(d / DEPTH_UNIT)
        raw = np.where((units > 0) & (units <= 65535), units, 0).astype(np.uint16)
        buffer = io.BytesIO()
        np.lib.format.write_array(buffer, raw)
        # Fixed timestamps inside the archive keep files byte-identical across runs.
        info = zipfile.ZipInfo(f"frames/{len(self.meta['frames']):06d}.npy", date_time=(2000, 1, 1, 0, 0, 0))
        info.compress_type = zipfile.ZIP_STORED  # deflating noisy depth cannot keep up with 30-90 fps
        self.zip.writestr(info, buffer.getvalue())
        self.meta["frames"].append({"index": int(frame.index), "time": float(frame.time)})
        return DepthFrame(
            raw.astype(np.float32) * np.float32(DEPTH_UNIT), frame.time, frame.intrinsics, frame.index
        )

    def close(self) -> Path:
        info = zipfile.ZipInfo("session.json", date_time=(2000, 1, 1, 0, 0, 0))
        info.compress_type = zipfile.ZIP_DEFLATED
        self.zip.writestr(info, json.dumps(self.meta, indent=1))
        self.zip.close()
        rename_into_place(self.temp, self.target)
        return self.target

    def abort(self) -> None:
        with contextlib.suppress(Exception):
            self.zip.close()
        with contextlib.suppress(FileNotFoundError):
            self.temp.unlink()


# What reading a damaged archive raises: bad headers, a bad deflate stream, a CRC
# mismatch, an encrypted member, an unknown compression method.
DAMAGED = (
    zipfile.BadZipFile,
    zipfile.LargeZipFile,
    zlib.error,
    OSError,
    EOFError,
    NotImplementedError,
    RuntimeError,
)
MAX_META_BYTES = 256 << 20  # session.json: about a million events
NPY_HEADER_BYTES = 4096  # generous for an .npy header


class SessionSource:
    """Replays a session file: its frames in order and its recorded HID events.

    The archive is untrusted: session.json is checked against the shape the
    writer makes, and every member is read with its uncompressed size bounded
    by what it can legitimately hold (a frame by the intrinsics' pixel count),
    so a zip bomb fails before it is inflated."""

    live = False

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise CelHairError(
                "no such session file", file=self.path, fix="pass session:FILE as written by --record"
            )
        try:
            self.zip = zipfile.ZipFile(self.path)
            meta = parse_json(self._member("session.json", MAX_META_BYTES), self.path)
        except DAMAGED as exc:
            raise CelHairError(
                f"not a celhair session file ({exc})", file=self.path, fix="record one with --record FILE"
            ) from None
        meta = obj(meta, "session.json", self.path, optional=False)
        if meta.get("version") != VERSION:
            raise CelHairError(
                f"session version {meta.get('version')!r} is not {VERSION}",
                file=self.path,
                fix="record it again with this celhair",
            )
        if meta.get("intrinsics") is None:
            raise CelHairError("session.json has no intrinsics", file=self.path, fix="record it again")
        self.intrinsics = Intrinsics.from_json(meta["intrinsics"], file=str(self.path))
        self.frame_meta = [
            (
                index(fm.get("index"), f"frames[{k}].index", self.path),
                number(fm.get("time"), f"frames[{k}].time", self.path),
            )
            for k, fm in enumerate(objects(meta.get("frames"), "frames", self.path))
        ]
        self.events = [
            HidEvent.from_json(e, f"events[{k}]", self.path)
            for k, e in enumerate(items(meta.get("events"), "events", self.path))
        ]
        self.devices = [
            text(d, f"devices[{k}]", self.path)
            for k, d in enumerate(items(meta.get("devices"), "devices", self.path))
        ]
        self.depth_unit = number(
            meta.get("depth_unit"), "depth_unit", self.path, DEPTH_UNIT, above=0, high=1.0
        )
        self.name = f"session:{self.path}"

    def _member(self, name: str, limit: int) -> bytes:
        """A member's bytes, refusing one missing or inflating past ``limit``."""
        try:
            info = self.zip.getinfo(name)
        except KeyError:
            raise CelHairError(f"the session has no {name}", file=self.path, fix="record it again") from None
        if info.file_size > limit:
            raise CelHairError(
                f"{name} claims {info.file_size} bytes uncompressed, more than the {limit} it can hold",
                file=self.path,
                fix="record the session again; this archive is not one celhair wrote",
            )
        try:
            with self.zip.open(info) as member:
                data = member.read(limit + 1)  # bounded even where the sizes in the archive lie
        except DAMAGED as exc:
            raise CelHairError(f"{name} is damaged ({exc})", file=self.path, fix="record it again") from None
        if len(data) > limit:
            raise CelHairError(f"{name} inflates past {limit} bytes", file=self.path, fix="record it again")
        return data

    def __len__(self) -> int:
        return len(self.frame_meta)

    def __iter__(self) -> Iterator[DepthFrame]:
        w, h = self.intrinsics.width, self.intrinsics.height
        limit = NPY_HEADER_BYTES + 2 * w * h
        for k, (number_, time) in enumerate(self.frame_meta):
            name = f"frames/{k:06d}.npy"
            try:
                raw = np.lib.format.read_array(io.BytesIO(self._member(name, limit)), allow_pickle=False)
            except (zipfile.BadZipFile, OSError, EOFError) as exc:
                raise CelHairError(
                    f"{name} is damaged ({exc})", file=self.path, fix="record it again"
                ) from None
            except (ValueError, SyntaxError, TokenError) as exc:  # a pickled object array, a bad header
                raise CelHairError(
                    f"{name} is not a plain depth array ({str(exc).splitlines()[0]})",
                    file=self.path,
                    fix="record it again; session frames are uint16 (H, W) arrays",
                ) from None
            if raw.ndim != 2 or raw.dtype.kind not in "uif":
                raise CelHairError(
                    f"{name} is a {raw.dtype} array of shape {raw.shape}, not an (H, W) depth image",
                    file=self.path,
                    fix="record it again; session frames are uint16 (H, W) arrays",
                )
            depth = raw.astype(np.float32) * np.float32(self.depth_unit)
            try:
                yield DepthFrame(depth, time, self.intrinsics, number_)
            except CelHairError as exc:
                raise exc.located(file=f"{self.path}:{name}") from None

    def close(self) -> None:
        self.zip.close()
