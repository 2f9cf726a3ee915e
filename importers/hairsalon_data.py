"""USC-HairSalon ``.data`` strand files.

Layout (little-endian): int32 strand count, then for each strand an int32 point
count followed by that many float32 (x, y, z) triples. The HairSalon models are
in metres with Y up (a head about 1.7 m above the floor); celhair assumes both,
``--scale`` and ``--source-up`` override. Strands of one point (bare scalp
samples in the database) carry no hair and are dropped by the importer.

The file is walked once per strand (a strand's offset depends on the counts
before it) with ``struct``; the points themselves are gathered in one numpy
step.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from celhair.errors import CelHairError
from celhair.importers.strands import Strands

METERS_PER_UNIT = 1.0
UP_AXIS = "y"


def _walk(data: bytes) -> tuple[np.ndarray, np.ndarray] | str:
    """(point-array byte offsets, counts) per strand, or what is wrong as text."""
    size = len(data)
    if size < 4:
        return f"the file has {size} bytes, too few for the int32 strand count"
    (strands,) = struct.unpack_from("<i", data, 0)
    if strands < 0:
        return f"the strand count is negative ({strands})"
    if 4 + 4 * strands > size:
        return f"the header says {strands} strands but {size} bytes can hold at most {(size - 4) // 4}"
    starts = np.empty(strands, dtype=np.int64)
    counts = np.empty(strands, dtype=np.int64)
    offset = 4
    unpack = struct.Struct("<i").unpack_from
    for i in range(strands):
        if offset + 4 > size:
            return f"truncated: strand {i} of {strands} has no point count (file ends at byte {size})"
        (n,) = unpack(data, offset)
        if n < 0:
            return f"strand {i} has a negative point count ({n})"
        offset += 4
        starts[i], counts[i] = offset, n
        offset += 12 * n
        if offset > size:
            short = offset - size
            return f"truncated: strand {i} of {strands} needs {n} points, the file ends {short} bytes early"
    if offset != size:
        return f"{size - offset} bytes follow the last strand"
    return starts, counts


def looks_like_data(data: bytes) -> bool:
    """Whether the bytes walk exactly as a ``.data`` file (content sniffing)."""
    return not isinstance(_walk(data), str)


def read_data(path: str | Path) -> Strands:
    """Read a ``.data`` file into :class:`Strands`; a bad file raises a one-line CelHairError."""
    path = Path(path)
    data = path.read_bytes()
    walked = _walk(data)
    if isinstance(walked, str):
        raise CelHairError(walked, file=path, fix="pass a complete USC-HairSalon .data file")
    starts, counts = walked
    total = int(counts.sum())
    # Byte offset of every point: its strand's start + 12 * its index within the strand.
    within = np.arange(total, dtype=np.int64) - np.repeat(np.cumsum(counts) - counts, counts)
    point_offsets = np.repeat(starts, counts) + 12 * within
    floats = np.frombuffer(data, dtype="<f4")  # the file is 4-byte aligned throughout
    index = (point_offsets // 4)[:, None] + np.arange(3)
    with np.errstate(invalid="ignore"):  # signalling NaNs in the file: refused just below
        points = floats[index].astype(np.float64)
    if not np.isfinite(points).all():
        bad = int(np.flatnonzero(~np.isfinite(points).all(axis=1))[0])
        raise CelHairError(f"point {bad} is not finite", file=path, fix="fix or remove that strand")
    return Strands(points=points, counts=counts)
