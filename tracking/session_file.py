"""Session files: depth frames and HID events with timestamps, recorded once and
replayed deterministically (re-run a capture with new thresholds).

A session file is a zip archive (any name; ``.session.zip`` by convention):

* ``session.json`` -- ``{"version": 1, "intrinsics": {...}, "frames": [{"index",
  "time"}], "events": [{"t", "device", "report" (hex), "unplugged"}],
  "devices": ["05f3:00ff", ...], "source": "..."}``
* ``frames/000000.npy`` ... -- one float32 (H, W) depth array in metres per frame.

Frames are streamed into the archive as they arrive and read back one at a time,
so long captures need no memory for all their frames.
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


class SessionWriter:
    """Records frames and events into a session file, renamed into place on close."""

    def __init__(self, target: str | os.PathLike[str], intrinsics: Intrinsics, source: str = "") -> None:
        self.target = Path(target)
        if not self.target.parent.is_dir():
            raise CelHairError("folder does not exist", file=self.target.parent, fix="create it first")
        self.temp = _temp_beside(self.target)
        self.zip = zipfile.ZipFile(self.temp, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1)
        self.meta = {"version": VERSION, "intrinsics": intrinsics.to_json(), "frames": [], "events": [],
                     "devices": [], "source": source}  # fmt: skip

    def add_device(self, key: str) -> None:
        if key not in self.meta["devices"]:
            self.meta["devices"].append(key)

    def add_event(self, event: HidEvent) -> None:
        self.meta["events"].append(event.to_json())

    def add_frame(self, frame: DepthFrame) -> None:
        buffer = io.BytesIO()
        np.lib.format.write_array(buffer, np.ascontiguousarray(frame.depth, dtype=np.float32))
        # Fixed timestamps inside the archive keep files byte-identical across runs.
        info = zipfile.ZipInfo(f"frames/{len(self.meta['frames']):06d}.npy", date_time=(2000, 1, 1, 0, 0, 0))
        info.compress_type = zipfile.ZIP_DEFLATED
        self.zip.writestr(info, buffer.getvalue())
        self.meta["frames"].append({"index": int(frame.index), "time": float(frame.time)})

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
            raise CelHairError("no such session file", file=self.path, fix="pass session:FILE as written by --record")
        try:
            self.zip = zipfile.ZipFile(self.path)
            meta = json.loads(self.zip.read("session.json"))
        except (zipfile.BadZipFile, KeyError, ValueError) as exc:
            raise CelHairError(
                f"not a celhair session file ({exc})", file=self.path, fix="record one with --record FILE"
            ) from None
        if meta.get("version") != VERSION:
            raise CelHairError(f"session version {meta.get('version')} is not {VERSION}", file=self.path,
                               fix="record it again with this celhair")  # fmt: skip
        self.intrinsics = Intrinsics.from_json(meta["intrinsics"], file=str(self.path))
        self.frame_meta = meta["frames"]
        self.events = [HidEvent.from_json(e) for e in meta["events"]]
        self.devices = list(meta.get("devices", []))
        self.name = f"session:{self.path}"

    def __len__(self) -> int:
        return len(self.frame_meta)

    def __iter__(self) -> Iterator[DepthFrame]:
        for k, fm in enumerate(self.frame_meta):
            depth = np.lib.format.read_array(io.BytesIO(self.zip.read(f"frames/{k:06d}.npy")))
            yield DepthFrame(depth, float(fm["time"]), self.intrinsics, int(fm["index"]))

    def close(self) -> None:
        self.zip.close()
