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
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from celhair.errors import CelHairError
from celhair.fileio import _temp_beside
from celhair.tracking.depth_frame import DepthFrame, Intrinsics
from celhair.tracking.hid_events import HidEvent

VERSION = 1
DEPTH_UNIT = 0.000125  # metres per stored unit


class SessionWriter:
    """Records frames and events into a session file, renamed into place on close."""

    def __init__(self, target: str | os.PathLike[str], intrinsics: Intrinsics, source: str = "") -> None:
        self.target = Path(target)
        if not self.target.parent.is_dir():
            raise CelHairError("folder does not exist", file=self.target.parent, fix="create it first")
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
        os.replace(self.temp, self.target)
        return self.target

    def abort(self) -> None:
        with contextlib.suppress(Exception):
            self.zip.close()
        with contextlib.suppress(FileNotFoundError):
            self.temp.unlink()


class SessionSource:
    """Replays a session file: its frames in order and its recorded HID events."""

    live = False

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise CelHairError(
                "no such session file", file=self.path, fix="pass session:FILE as written by --record"
            )
        try:
            self.zip = zipfile.ZipFile(self.path)
            meta = json.loads(self.zip.read("session.json"))
        except (zipfile.BadZipFile, KeyError, ValueError) as exc:
            raise CelHairError(
                f"not a celhair session file ({exc})", file=self.path, fix="record one with --record FILE"
            ) from None
        if meta.get("version") != VERSION:
            raise CelHairError(
                f"session version {meta.get('version')} is not {VERSION}",
                file=self.path,
                fix="record it again with this celhair",
            )
        self.intrinsics = Intrinsics.from_json(meta["intrinsics"], file=str(self.path))
        self.frame_meta = meta["frames"]
        self.events = [HidEvent.from_json(e) for e in meta["events"]]
        self.devices = list(meta.get("devices", []))
        self.depth_unit = float(meta.get("depth_unit", DEPTH_UNIT))
        self.name = f"session:{self.path}"

    def __len__(self) -> int:
        return len(self.frame_meta)

    def __iter__(self) -> Iterator[DepthFrame]:
        for k, fm in enumerate(self.frame_meta):
            raw = np.lib.format.read_array(io.BytesIO(self.zip.read(f"frames/{k:06d}.npy")))
            depth = raw.astype(np.float32) * np.float32(self.depth_unit)
            yield DepthFrame(depth, float(fm["time"]), self.intrinsics, int(fm["index"]))

    def close(self) -> None:
        self.zip.close()
