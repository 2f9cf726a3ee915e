"""Cem Yuksel's ``.hair`` strand format (cyHairFile), read with numpy.

Layout (little-endian): a 128-byte header, then the arrays its flags name, in
this order::

    bytes 0-3    "HAIR"
    4-7          strand count S (uint32)
    8-11         total point count P (uint32)
    12-15        flags: 1 segments, 2 points, 4 thickness, 8 transparency, 16 colours
    16-19        default segment count (uint32), used when there is no segments array
    20-23        default thickness (float32)
    24-27        default transparency (float32)
    28-39        default colour (3 float32)
    40-127       info string
    segments     uint16 per strand (points per strand = segments + 1)
    points       3 float32 per point
    thickness    1 float32 per point
    transparency 1 float32 per point
    colours      3 float32 per point

What the groom gets: points as they are; ``thickness`` (a diameter) becomes
radius = thickness / 2, ``colours`` become ``primvars:displayColor`` and
``transparency`` becomes ``primvars:displayOpacity`` = 1 - transparency. The
format names no units or up axis; celhair assumes centimetres (metersPerUnit
0.01) and Z up, as in the published hair models; ``--scale`` and
``--source-up`` override both.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from celhair.errors import CelHairError
from celhair.importers.strands import Strands

MAGIC = b"HAIR"
HEADER_BYTES = 128
HAS_SEGMENTS, HAS_POINTS, HAS_THICKNESS, HAS_TRANSPARENCY, HAS_COLORS = 1, 2, 4, 8, 16
METERS_PER_UNIT = 0.01
UP_AXIS = "z"

_HEADER = np.dtype(
    [
        ("magic", "S4"),
        ("strands", "<u4"),
        ("points", "<u4"),
        ("flags", "<u4"),
        ("default_segments", "<u4"),
        ("default_thickness", "<f4"),
        ("default_transparency", "<f4"),
        ("default_color", "<f4", (3,)),
        ("info", "S88"),
    ]
)


def read_hair(path: str | Path) -> Strands:
    """Read a ``.hair`` file into :class:`Strands`; a bad file raises a one-line CelHairError."""
    path = Path(path)
    data = path.read_bytes()
    if len(data) < 4 or data[:4] != MAGIC:
        found = data[:4].decode("latin-1") if data else "an empty file"
        raise CelHairError(
            f"wrong magic: expected 'HAIR' in bytes 0-3, found {found!r}",
            file=path,
            fix="pass a Cem Yuksel .hair file",
        )
    if len(data) < HEADER_BYTES:
        raise CelHairError(
            f"truncated header: {len(data)} bytes, a .hair header has {HEADER_BYTES}",
            file=path,
            fix="re-export the file",
        )
    header = np.frombuffer(data, dtype=_HEADER, count=1)[0]
    strands, points, flags = int(header["strands"]), int(header["points"]), int(header["flags"])
    if not flags & HAS_POINTS:
        raise CelHairError(
            "the header's flags name no points array", file=path, fix="export the strand points"
        )
    arrays = [
        ("segments", HAS_SEGMENTS, np.dtype("<u2"), strands, ()),
        ("points", HAS_POINTS, np.dtype("<f4"), points, (3,)),
        ("thickness", HAS_THICKNESS, np.dtype("<f4"), points, ()),
        ("transparency", HAS_TRANSPARENCY, np.dtype("<f4"), points, ()),
        ("colours", HAS_COLORS, np.dtype("<f4"), points, (3,)),
    ]
    needed = HEADER_BYTES + sum(
        n * dtype.itemsize * int(np.prod(shape, dtype=np.int64))
        for _, flag, dtype, n, shape in arrays
        if flags & flag
    )
    if needed > len(data):
        named = ", ".join(name for name, flag, *_ in arrays if flags & flag)
        raise CelHairError(
            f"the header's counts ({strands} strands, {points} points, arrays {named}) need {needed} bytes "
            f"but the file has {len(data)}: the header is wrong or an array is truncated",
            file=path,
            fix="re-export the file, it is incomplete",
        )
    if not flags & HAS_SEGMENTS:  # check the implied point count before making a counts array
        implied = strands * (int(header["default_segments"]) + 1)
        if implied != points:
            raise CelHairError(
                f"the header says {points} points but {strands} strands x (default segments + 1) "
                f"gives {implied}",
                file=path,
                fix="re-export the file; the point count and the segments disagree",
            )
    values: dict[str, np.ndarray] = {}
    offset = HEADER_BYTES
    for name, flag, dtype, n, shape in arrays:
        if flags & flag:
            size = n * int(np.prod(shape, dtype=np.int64))
            values[name] = np.frombuffer(data, dtype=dtype, count=size, offset=offset).reshape((n, *shape))
            offset += size * dtype.itemsize
    if "segments" in values:
        total = int(values["segments"].sum(dtype=np.int64)) + strands  # no int64 copy before the check
        if total != points:
            raise CelHairError(
                f"the header says {points} points but the segments array gives {total}",
                file=path,
                fix="re-export the file; the point count and the segments disagree",
            )
        counts = values["segments"].astype(np.int64) + 1
    else:
        counts = np.full(strands, int(header["default_segments"]) + 1, dtype=np.int64)
    with np.errstate(invalid="ignore"):  # signalling NaNs in the file: refused just below
        pts = values["points"].astype(np.float64)
    if not np.isfinite(pts).all():
        bad = int(np.flatnonzero(~np.isfinite(pts).all(axis=1))[0])
        raise CelHairError(f"point {bad} is not finite", file=path, fix="fix or remove that strand")
    for name in ("thickness", "transparency", "colours"):
        if name in values and not np.isfinite(values[name]).all():
            bad = int(np.flatnonzero(~np.isfinite(values[name]).reshape(points, -1).all(axis=1))[0])
            raise CelHairError(
                f"the {name} of point {bad} is not finite", file=path, fix="re-export the file"
            )
    attributes: dict[str, np.ndarray] = {}
    if "thickness" in values:
        attributes["radius"] = values["thickness"].astype(np.float64) / 2.0
    if "transparency" in values:
        attributes["opacity"] = 1.0 - values["transparency"].astype(np.float64)
    if "colours" in values:
        attributes["color"] = values["colours"].astype(np.float64)
    return Strands(points=pts, counts=counts, attributes=attributes)
