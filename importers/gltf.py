"""The glTF 2.0 container (binary ``.glb``/``.vrm`` or ``.gltf`` JSON) and its node
hierarchy with world transforms.

Only the JSON matters for spring bones and colliders: nodes carry ``matrix`` or
``translation``/``rotation``/``scale`` and ``children``; meshes and buffers are
not read. glTF is Y up, in metres, right-handed; matrices here use USD's
row-vector convention (``world = [p, 1] @ M``).

Binary layout: 12-byte header ``"glTF"``, uint32 version (2), uint32 total
length; then chunks of uint32 length, uint32 type (``JSON`` first, then an
optional ``BIN``).
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

from celhair.errors import CelHairError

GLB_MAGIC = b"glTF"
JSON_CHUNK = 0x4E4F534A
METERS_PER_UNIT = 1.0
UP_AXIS = "y"


def read_gltf_json(path: str | Path) -> dict:
    """The glTF JSON document of a ``.glb``/``.vrm`` or ``.gltf`` file."""
    path = Path(path)
    data = path.read_bytes()
    if data[:4] == GLB_MAGIC:
        if len(data) < 20:
            raise CelHairError("truncated glTF binary header", file=path, fix="re-export the file")
        version, length = struct.unpack_from("<II", data, 4)
        if version != 2:
            raise CelHairError(
                f"glTF binary version {version}, only 2 is supported", file=path, fix="export glTF 2.0"
            )
        if length > len(data):
            raise CelHairError(
                f"the glTF header says {length} bytes but the file has {len(data)}",
                file=path,
                fix="re-export the file",
            )
        chunk_length, chunk_type = struct.unpack_from("<II", data, 12)
        if chunk_type != JSON_CHUNK:
            raise CelHairError("the first glTF chunk is not JSON", file=path, fix="re-export the file")
        if 20 + chunk_length > len(data):
            raise CelHairError("the glTF JSON chunk is truncated", file=path, fix="re-export the file")
        text = data[20 : 20 + chunk_length]
    else:
        text = data
    try:
        document = json.loads(text.decode("utf-8-sig"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CelHairError(
            f"the glTF JSON does not parse ({exc})", file=path, fix="re-export the file"
        ) from None
    if not isinstance(document, dict) or "asset" not in document:
        raise CelHairError("JSON without a glTF 'asset' object", file=path, fix="pass a glTF 2.0 or VRM file")
    return document


def _local_matrix(node: dict) -> np.ndarray:
    """A node's local matrix, row-vector convention."""
    if "matrix" in node:
        return np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4)  # column-major = row-vector rows
    x, y, z, w = (float(v) for v in node.get("rotation", (0.0, 0.0, 0.0, 1.0)))
    rotation = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    scale = np.asarray(node.get("scale", (1.0, 1.0, 1.0)), dtype=np.float64)
    m = np.eye(4)
    m[:3, :3] = (rotation * scale).T  # column-vector R S, transposed for row vectors
    m[3, :3] = np.asarray(node.get("translation", (0.0, 0.0, 0.0)), dtype=np.float64)
    return m


class NodeTree:
    """The node hierarchy: parents, children and world matrices of every node."""

    def __init__(self, document: dict, file: str | Path | None = None) -> None:
        nodes = document.get("nodes", [])
        self.names = [str(n.get("name") or f"node{i}") for i, n in enumerate(nodes)]
        self.children = [list(n.get("children", [])) for n in nodes]
        self.parent = np.full(len(nodes), -1, dtype=np.int64)
        for i, kids in enumerate(self.children):
            for k in kids:
                if not 0 <= k < len(nodes) or self.parent[k] != -1:
                    raise CelHairError(
                        f"node {i} has a bad child index {k}", file=file, fix="re-export the file"
                    )
                self.parent[k] = i
        local = [_local_matrix(n) for n in nodes]
        self.world = np.zeros((len(nodes), 4, 4))
        order = [i for i in range(len(nodes)) if self.parent[i] < 0]
        for i in order:  # breadth first from the roots; the list grows as it is walked
            p = self.parent[i]
            self.world[i] = local[i] if p < 0 else local[i] @ self.world[p]
            order.extend(self.children[i])
        self.count = len(nodes)

    def check(self, index: int, what: str, file: str | Path | None = None) -> int:
        if not isinstance(index, int) or not 0 <= index < self.count:
            raise CelHairError(
                f"{what} names node {index}, which does not exist", file=file, fix="re-export the file"
            )
        return index

    def position(self, index: int) -> np.ndarray:
        return self.world[index, 3, :3].copy()

    def transform_point(self, index: int, local: np.ndarray) -> np.ndarray:
        """A point in a node's local space, in world space."""
        return np.append(np.asarray(local, dtype=np.float64), 1.0) @ self.world[index][:, :3]
