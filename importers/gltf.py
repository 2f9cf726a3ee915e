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

import struct
from pathlib import Path

import numpy as np

from celhair.errors import CelHairError
from celhair.json_values import index, items, objects, parse_json, text, vector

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
        payload = data[20 : 20 + chunk_length]
    else:
        payload = data
    document = parse_json(payload, path)
    if not isinstance(document, dict) or "asset" not in document:
        raise CelHairError("JSON without a glTF 'asset' object", file=path, fix="pass a glTF 2.0 or VRM file")
    return document


def _local_matrix(node: dict, where: str, file: Path | None) -> np.ndarray:
    """A node's local matrix, row-vector convention."""
    if node.get("matrix") is not None:
        values = vector(node["matrix"], 16, f"{where}.matrix", file)
        return np.asarray(values, dtype=np.float64).reshape(4, 4)  # column-major = row-vector rows
    x, y, z, w = vector(node.get("rotation"), 4, f"{where}.rotation", file, (0.0, 0.0, 0.0, 1.0))
    rotation = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    scale = np.asarray(vector(node.get("scale"), 3, f"{where}.scale", file, (1.0, 1.0, 1.0)))
    m = np.eye(4)
    m[:3, :3] = (rotation * scale).T  # column-vector R S, transposed for row vectors
    m[3, :3] = vector(node.get("translation"), 3, f"{where}.translation", file, (0.0, 0.0, 0.0))
    return m


class NodeTree:
    """The node hierarchy: parents, children and world matrices of every node.

    The hierarchy must be a forest, as glTF requires: a node with two parents,
    a child index out of range and a cycle (a node that is its own ancestor) are
    refused, so walks down the tree always end."""

    def __init__(self, document: dict, file: str | Path | None = None) -> None:
        file = None if file is None else Path(file)
        nodes = objects(document.get("nodes"), "nodes", file)
        self.names = [
            text(n.get("name"), f"nodes[{i}].name", file) or f"node{i}" for i, n in enumerate(nodes)
        ]
        self.children = [
            [
                index(k, f"nodes[{i}].children[{j}]", file)
                for j, k in enumerate(items(n.get("children"), f"nodes[{i}].children", file))
            ]
            for i, n in enumerate(nodes)
        ]
        self.parent = np.full(len(nodes), -1, dtype=np.int64)
        for i, kids in enumerate(self.children):
            for k in kids:
                if k >= len(nodes) or self.parent[k] != -1 or k == i:
                    problem = (
                        "out of range"
                        if k >= len(nodes)
                        else "its own child"
                        if k == i
                        else "a second parent's child"
                    )
                    raise CelHairError(
                        f"nodes[{i}] has a bad child index {k} ({problem})",
                        file=file,
                        fix="re-export the file",
                    )
                self.parent[k] = i
        local = [_local_matrix(n, f"nodes[{i}]", file) for i, n in enumerate(nodes)]
        self.world = np.zeros((len(nodes), 4, 4))
        order = [i for i in range(len(nodes)) if self.parent[i] < 0]
        for i in order:  # breadth first from the roots; the list grows as it is walked
            p = self.parent[i]
            self.world[i] = local[i] if p < 0 else local[i] @ self.world[p]
            order.extend(self.children[i])
        if len(order) != len(nodes):  # every node has one parent, so the unreached ones form cycles
            unreached = sorted(set(range(len(nodes))) - set(order))
            raise CelHairError(
                f"nodes {unreached[:5]} form a cycle (each is its own ancestor)",
                file=file,
                fix="re-export the file; a glTF node hierarchy is a tree",
            )
        if not np.isfinite(self.world).all():
            bad = int(np.flatnonzero(~np.isfinite(self.world).reshape(len(nodes), -1).all(axis=1))[0])
            raise CelHairError(
                f"nodes[{bad}]'s world transform is not finite (its transforms overflow)",
                file=file,
                fix="re-export the file with sane node transforms",
            )
        self.count = len(nodes)

    def check(self, node: object, what: str, file: str | Path | None = None) -> int:
        """A node index read from the JSON at ``what``, checked to exist."""
        if isinstance(node, bool) or not isinstance(node, int) or not 0 <= node < self.count:
            raise CelHairError(
                f"{what} names node {node!r}, which does not exist", file=file, fix="re-export the file"
            )
        return node

    def position(self, index: int) -> np.ndarray:
        return self.world[index, 3, :3].copy()

    def transform_point(self, index: int, local: np.ndarray) -> np.ndarray:
        """A point in a node's local space, in world space."""
        return np.append(np.asarray(local, dtype=np.float64), 1.0) @ self.world[index][:, :3]
