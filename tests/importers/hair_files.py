"""Writers of hair files straight from their specifications (../shared/data/README.md),
used to make test fixtures and the benchmark's input; plus seeded synthetic strands.

They are written independently of the readers: struct/bytes laid out field by field.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np


def write_hair(
    path: str | Path,
    points: np.ndarray,
    counts: np.ndarray,
    *,
    segments_array: bool = True,
    thickness: np.ndarray | None = None,
    transparency: np.ndarray | None = None,
    colors: np.ndarray | None = None,
    default_segments: int | None = None,
    header_points: int | None = None,
    magic: bytes = b"HAIR",
    info: bytes = b"celhair test fixture",
) -> Path:
    """A Cem Yuksel .hair file: 128-byte header, then the flagged arrays in order."""
    points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    counts = np.asarray(counts, dtype=np.int64)
    flags = 2 | (1 if segments_array else 0)
    flags |= 4 if thickness is not None else 0
    flags |= 8 if transparency is not None else 0
    flags |= 16 if colors is not None else 0
    if default_segments is None:
        default_segments = int(counts[0]) - 1
    header = magic[:4]
    header += struct.pack(
        "<III", counts.size, points.shape[0] if header_points is None else header_points, flags
    )
    header += struct.pack("<I", default_segments)
    header += struct.pack("<ff", 0.1, 0.0)  # default thickness, transparency
    header += struct.pack("<fff", 1.0, 1.0, 1.0)  # default colour
    header += info[:88].ljust(88, b"\0")
    assert len(header) == 128
    body = b""
    if segments_array:
        body += struct.pack(f"<{counts.size}H", *(int(c) - 1 for c in counts))
    body += points.astype("<f4").tobytes()
    for array, width in ((thickness, 1), (transparency, 1), (colors, 3)):
        if array is not None:
            body += np.asarray(array, dtype="<f4").reshape(-1, width).tobytes()
    path = Path(path)
    path.write_bytes(header + body)
    return path


def write_data(path: str | Path, points: np.ndarray, counts: np.ndarray) -> Path:
    """A USC-HairSalon .data file: int32 strand count, then per strand int32 n and n float32 xyz."""
    points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    out = [struct.pack("<i", len(counts))]
    start = 0
    for n in counts:
        out.append(struct.pack("<i", int(n)))
        out.append(points[start : start + int(n)].astype("<f4").tobytes())
        start += int(n)
    path = Path(path)
    path.write_bytes(b"".join(out))
    return path


def write_glb(path: str | Path, document: dict) -> Path:
    """A glTF binary with one JSON chunk (padded with spaces to 4 bytes)."""
    text = json.dumps(document).encode()
    text += b" " * (-len(text) % 4)
    chunk = struct.pack("<II", len(text), 0x4E4F534A) + text
    path = Path(path)
    path.write_bytes(b"glTF" + struct.pack("<II", 2, 12 + len(chunk)) + chunk)
    return path


def read_glb_json(path: str | Path) -> dict:
    """The JSON chunk of a glTF binary, read per the container layout."""
    data = Path(path).read_bytes()
    (length,) = struct.unpack_from("<I", data, 12)
    return json.loads(data[20 : 20 + length])


def synthetic_strands(
    strands: int, points: int, seed: int = 0, length: float = 30.0
) -> tuple[np.ndarray, np.ndarray]:
    """Seeded wavy strands growing out of a sphere of radius 10 (cm-like units):
    (strands * points, 3) points and counts."""
    rng = np.random.default_rng(seed)
    direction = rng.normal(size=(strands, 3))
    direction[:, 2] = np.abs(direction[:, 2])  # the upper half of the scalp
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    roots = 10.0 * direction
    s = np.linspace(0.0, 1.0, points)
    down = np.array([0.0, 0.0, -1.0])
    # Out along the normal, then falling with gravity, with a seeded wave.
    path = roots[:, None, :] + length * (
        direction[:, None, :] * (0.4 * s)[None, :, None] + down * (0.8 * s**2)[None, :, None]
    )
    phase = rng.uniform(0, 2 * np.pi, size=(strands, 1))
    wave = 0.8 * np.sin(6.0 * s[None, :] + phase)
    side = np.cross(direction, down)
    side /= np.maximum(np.linalg.norm(side, axis=1, keepdims=True), 1e-9)
    path += side[:, None, :] * wave[:, :, None]
    return path.reshape(-1, 3), np.full(strands, points)
