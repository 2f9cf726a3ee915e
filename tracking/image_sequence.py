"""Depth frames from a folder of images, read with OpenImageIO.

Frames are 16-bit PNG (or TIFF) holding raw sensor values, or EXR holding
depth as floats; depth in metres = value x ``depth_unit``. Files are taken in
natural order of their names (``30.png`` before ``110.png``); when every stem is
a number it is the frame number and the timestamp is ``number / fps``.

The sidecar is a small JSON file, ``depth.json`` in the folder or its parent
(or ``--intrinsics FILE``)::

    {"depth_unit": 0.000125, "fx": 476.007, "fy": 476.007,
     "cx": 313.683, "cy": 242.755, "fps": 30}

``width``/``height`` default to the first frame's size; ``depth_unit`` defaults
to 1 for float images and must be given for integer ones. Without a JSON
sidecar, a ``readme.txt`` in the folder or its parent giving "principal point =
(cx, cy)", "focal length = f" and "depth unit = X mm" lines is read instead --
the way the public SR305 hand-depth dataset ships its parameters.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from celhair.errors import CelHairError
from celhair.json_values import number, parse_json
from celhair.tracking.depth_frame import MAX_SIDE, DepthFrame, Intrinsics

MAX_PIXELS = MAX_SIDE * MAX_SIDE

IMAGE_SUFFIXES = (".png", ".exr", ".tif", ".tiff")
SIDECAR_NAME = "depth.json"
MAX_SIDECAR_BYTES = 1 << 20


def _natural_key(path: Path) -> tuple:
    return tuple(int(part) if part.isdigit() else part for part in re.split(r"(\d+)", path.stem))


def _readme_sidecar(path: Path) -> dict | None:
    """Intrinsics and depth unit from a dataset readme's parameter lines."""
    text = path.read_text(errors="replace")
    pp = re.search(r"principal point\s*=\s*\(\s*([-\d.]+)\s*,\s*([-\d.]+)\s*\)", text, re.I)
    fl = re.search(r"focal length\s*=\s*([-\d.]+)", text, re.I)
    du = re.search(r"depth unit\s*=\s*([-\d.]+)\s*(mm|m)\b", text, re.I)
    if not (pp and fl and du):
        return None
    try:
        unit = float(du.group(1)) * (0.001 if du.group(2).lower() == "mm" else 1.0)
        return {
            "cx": float(pp.group(1)),
            "cy": float(pp.group(2)),
            "f": float(fl.group(1)),
            "depth_unit": unit,
        }
    except ValueError:  # "1.2.3" matches the pattern but is no number
        return None


def find_sidecar(folder: Path) -> tuple[dict, Path] | None:
    """The sidecar for a frame folder: depth.json here or above, else a readme's parameters."""
    for place in (folder, folder.parent):
        candidate = place / SIDECAR_NAME
        if candidate.is_file():
            return _load_json(candidate), candidate
    for place in (folder, folder.parent):
        for name in ("readme.txt", "README.txt", "README.md"):
            candidate = place / name
            if candidate.is_file():
                found = _readme_sidecar(candidate)
                if found is not None:
                    return found, candidate
    return None


def _load_json(path: Path) -> dict:
    try:
        if path.stat().st_size > MAX_SIDECAR_BYTES:
            raise CelHairError(
                "too large to be a sidecar", file=path, fix="pass the depth.json of the frames"
            )
        data = parse_json(path.read_bytes(), path)
    except OSError as exc:
        raise CelHairError(
            f"not a readable JSON sidecar ({exc.strerror})", file=path, fix="write valid JSON"
        ) from None
    if not isinstance(data, dict):
        raise CelHairError("the sidecar is not a JSON object", file=path, fix='write {"fx": ..., ...}')
    return data


def read_depth_image(path: Path, depth_unit: float | None) -> np.ndarray:
    """One depth image in metres (float32), 0 where there is no data."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise CelHairError(
            f"OpenImageIO cannot read it ({oiio.geterror()})", file=path, fix="pass 16-bit PNG or EXR"
        )
    try:
        spec = inp.spec()
        is_float = spec.format.basetype in (oiio.FLOAT, oiio.HALF, oiio.DOUBLE)
        if not is_float and spec.format.basetype not in (oiio.UINT16, oiio.UINT32):
            raise CelHairError(
                f"{spec.format} depth image: only 16/32-bit unsigned or float frames hold sensor depth",
                file=path,
                fix="pass 16-bit PNG/TIFF or float EXR depth frames",
            )
        if spec.nchannels < 1 or spec.width < 1 or spec.height < 1 or spec.width * spec.height > MAX_PIXELS:
            raise CelHairError(
                f"a {spec.width}x{spec.height} image is not a depth frame",
                file=path,
                fix="pass depth frames of a sensor's size",
            )
        # Native type (no conversion: OIIO rescales integer types it converts).
        pixels = inp.read_image(0, 0, 0, 1, oiio.FLOAT if is_float else spec.format)
    finally:
        inp.close()
    if pixels is None:
        raise CelHairError("could not read the pixels", file=path, fix="check the file is a complete image")
    raw = np.asarray(pixels).reshape(spec.height, spec.width, -1)[..., 0]  # the first channel is depth
    if depth_unit is None:
        if not is_float:
            raise CelHairError(
                "integer depth image but no depth unit", file=path, fix=f"give depth_unit in {SIDECAR_NAME}"
            )
        depth_unit = 1.0
    depth = raw.astype(np.float32) * np.float32(depth_unit)
    depth[~np.isfinite(depth)] = 0.0
    return depth


MAX_DEPTH_UNIT = 1.0  # metres per stored unit: float EXR depth is 1, sensors store far less
MAX_FPS = 10_000.0


def sidecar_units(data: dict, file: Path) -> tuple[float | None, float]:
    """(depth_unit or None, fps) of a sidecar: depth_unit in (0, 1] m, fps in (0, 10000]."""
    depth_unit = None
    if data.get("depth_unit") is not None:
        depth_unit = number(data["depth_unit"], "depth_unit", file, above=0)
        if depth_unit > MAX_DEPTH_UNIT:
            raise CelHairError(
                f"depth_unit {depth_unit:g} m per unit is past the {MAX_DEPTH_UNIT:g} m cap",
                file=file,
                fix="give depth_unit in metres per stored value (0.000125 for an SR305)",
            )
    fps = number(data.get("fps"), "fps", file, 30.0, above=0, high=MAX_FPS)
    return depth_unit, fps


class ImageSequenceSource:
    """Depth frames from a folder of 16-bit PNG / EXR images with a JSON sidecar."""

    live = False

    def __init__(self, folder: Path, *, sidecar: str | Path | None = None) -> None:
        folder = Path(folder)
        if not folder.is_dir():
            raise CelHairError(
                "no such folder of depth frames", file=folder, fix="pass seq:DIR with image files"
            )
        self.files = sorted(
            (
                p
                for p in folder.iterdir()
                if p.suffix.lower() in IMAGE_SUFFIXES and not p.name.startswith(".")
            ),
            key=_natural_key,
        )
        if not self.files:
            raise CelHairError(
                "the folder holds no PNG or EXR frames", file=folder, fix="point seq: at the frames"
            )
        if sidecar is not None:
            found = (_load_json(Path(sidecar)), Path(sidecar))
        else:
            found = find_sidecar(folder)
        if found is None:
            raise CelHairError(
                f"no {SIDECAR_NAME} sidecar beside the frames",
                file=folder,
                fix=f"write {folder / SIDECAR_NAME} with "
                '{"depth_unit": ..., "fx": ..., "fy": ..., "cx": ..., "cy": ...} or pass --intrinsics FILE',
            )
        data, self.sidecar_path = found
        self.depth_unit, self.fps = sidecar_units(data, self.sidecar_path)
        first = read_depth_image(self.files[0], self.depth_unit if self.depth_unit is not None else 1.0)
        data = {"height": first.shape[0], "width": first.shape[1], **data}
        self.intrinsics = Intrinsics.from_json(data, file=str(self.sidecar_path))
        self.name = f"seq:{folder}"
        self.events = []
        stems = [p.stem for p in self.files]
        numbered = all(s.isdigit() for s in stems)
        self.timestamps = (
            np.array([int(s) for s in stems], dtype=np.float64) / self.fps
            if numbered
            else np.arange(len(self.files), dtype=np.float64) / self.fps
        )
        self.numbers = [int(s) for s in stems] if numbered else list(range(len(self.files)))

    def __len__(self) -> int:
        return len(self.files)

    def __iter__(self) -> Iterator[DepthFrame]:
        for path, time, frame_number in zip(self.files, self.timestamps, self.numbers, strict=True):
            depth = read_depth_image(path, self.depth_unit)
            try:
                yield DepthFrame(depth, float(time), self.intrinsics, frame_number)
            except CelHairError as exc:
                raise exc.located(file=path) from None

    def close(self) -> None:
        pass
