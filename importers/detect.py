"""Which importer reads a file, decided by its content.

Magic bytes first (``HAIR``, ``glTF``, ``#usda``, ``PXR-USDC``, a zip's ``PK``
for ``.usdz``), then JSON with a glTF ``asset``, then the ``.data`` layout
(which has no magic: the strand counts must walk exactly to the end of the
file). Only when the content matches nothing does the extension pick the reader,
so that reader can say what is wrong (a ``.hair`` with a wrong magic, a
truncated ``.data``).
"""

from __future__ import annotations

from pathlib import Path

from celhair.errors import CelHairError
from celhair.importers.hairsalon_data import looks_like_data

FORMATS = ("hair", "data", "gltf", "usd")
_BY_EXTENSION = {
    ".hair": "hair",
    ".data": "data",
    ".vrm": "gltf",
    ".glb": "gltf",
    ".gltf": "gltf",
    ".usd": "usd",
    ".usda": "usd",
    ".usdc": "usd",
    ".usdz": "usd",
}


def detect_format(path: str | Path) -> str:
    """One of :data:`FORMATS` for the file at ``path``."""
    path = Path(path)
    if not path.exists():
        raise CelHairError("no such file", file=path, fix="check the path")
    if path.is_dir():
        raise CelHairError(
            "is a folder, not a hair file", file=path, fix="pass a .hair, .data, .vrm, .gltf or USD file"
        )
    with path.open("rb") as f:
        head = f.read(64)
    if head[:4] == b"HAIR":
        return "hair"
    if head[:4] == b"glTF":
        return "gltf"
    if head.startswith((b"#usda", b"PXR-USDC")) or (head[:2] == b"PK" and path.suffix.lower() == ".usdz"):
        return "usd"
    if head.lstrip(b"\xef\xbb\xbf \t\r\n")[:1] == b"{":
        return "gltf"
    if path.stat().st_size <= 1 << 31 and looks_like_data(path.read_bytes()):
        return "data"
    by_extension = _BY_EXTENSION.get(path.suffix.lower())
    if by_extension:
        return by_extension
    raise CelHairError(
        "unknown file format (not .hair, .data, glTF/VRM or USD by content)",
        file=path,
        fix="pass a Cem Yuksel .hair, USC-HairSalon .data, VRM/glTF or USD file",
    )
