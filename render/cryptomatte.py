"""Cryptomatte 1.2 ID mattes (Psyop's specification, as Nuke, Fusion, Blender's
compositor and OIIO-based tools read it) so compositors can pick prims (the hair
prims, wisp groups such as ``Bangs``, and meshes) and materials.

The C++ renderer counts, per pixel, how many of its samples hit each id
(``RenderOutputs.coverage``); outline coverage is then given to the prim whose
edge draws the line, so the coverages of a pixel sum to its alpha. Each layer
``TYPE`` (``CryptoObject``: prim paths, ``CryptoMaterial``: material paths)
holds ``RANKS`` (id, coverage) pairs in the float32 channels
``TYPE00.R G B A``, ``TYPE01.R G B A``, ..., highest coverage first, ids as
MurmurHash3_32 of the name with its bits read as a float32 (exponent 0 or 255
avoided by flipping bit 23, as the specification says). The header carries, for
each layer with key = the first 7 hex digits of md5(TYPE)::

    cryptomatte/<key>/name = TYPE
    cryptomatte/<key>/hash = "MurmurHash3_32"
    cryptomatte/<key>/conversion = "uint32_to_float32"
    cryptomatte/<key>/manifest = {"<name>": "<8 hex digits>", ...}
"""

from __future__ import annotations

import hashlib
import json

import numpy as np

RANKS = 4  # two RGBA channel groups
LAYERS = ("CryptoObject", "CryptoMaterial")


def murmur3_32(data: bytes, seed: int = 0) -> int:
    """MurmurHash3 x86 32-bit (Austin Appleby's reference) of ``data``."""
    c1, c2, mask = 0xCC9E2D51, 0x1B873593, 0xFFFFFFFF
    h = seed & mask
    body = len(data) // 4 * 4
    for i in range(0, body, 4):
        k = int.from_bytes(data[i : i + 4], "little")
        k = (k * c1) & mask
        k = ((k << 15) | (k >> 17)) & mask
        k = (k * c2) & mask
        h ^= k
        h = ((h << 13) | (h >> 19)) & mask
        h = (h * 5 + 0xE6546B64) & mask
    tail = data[body:]
    k = 0
    for i, byte in enumerate(tail):
        k |= byte << (8 * i)
    if tail:
        k = (k * c1) & mask
        k = ((k << 15) | (k >> 17)) & mask
        k = (k * c2) & mask
        h ^= k
    h ^= len(data)
    h ^= h >> 16
    h = (h * 0x85EBCA6B) & mask
    h ^= h >> 13
    h = (h * 0xC2B2AE35) & mask
    h ^= h >> 16
    return h


def name_hash(name: str) -> int:
    """The Cryptomatte id of a name: MurmurHash3_32 with exponent 0 / 255 avoided."""
    h = murmur3_32(name.encode("utf-8"))
    exponent = (h >> 23) & 0xFF
    if exponent in (0, 255):
        h ^= 1 << 23
    return h


def hash_as_float(h: np.ndarray | int) -> np.ndarray:
    return np.asarray(h, dtype=np.uint32).view(np.float32)


def layer_key(layer: str) -> str:
    return hashlib.md5(layer.encode("utf-8")).hexdigest()[:7]


def fold_outlines(
    ids: np.ndarray, cover: np.ndarray, outline: np.ndarray, owner: np.ndarray, threads: int = 0
) -> None:
    """Composite outline coverage into the per-pixel (id, coverage) slots in place,
    as the beauty's alpha is: every slot scales by (1 - c) and c goes to the
    ``owner`` id's slot (a free one, else the smallest). In C++, the GIL released."""
    from celhair._core import render as core

    core.fold_outlines(ids, cover, np.ascontiguousarray(outline, dtype=np.float32), owner, threads)


def ranked(labels: np.ndarray, cover: np.ndarray, ranks: int = RANKS) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel, merge slots with the same label (>= 0; -1 = empty) and keep the
    ``ranks`` largest: (labels, coverage), each (H, W, ranks), -1 / 0 past the end."""
    labels = labels.copy()
    cover = np.where(labels >= 0, cover, 0.0).astype(np.float32)
    slots = labels.shape[-1]
    for k in range(1, slots):
        for j in range(k):
            same = (labels[..., k] == labels[..., j]) & (labels[..., k] >= 0)
            cover[..., j] += np.where(same, cover[..., k], 0.0)
            cover[..., k] = np.where(same, 0.0, cover[..., k])
            labels[..., k] = np.where(same, -1, labels[..., k])
    order = np.argsort(-cover, axis=-1, kind="stable")[..., :ranks]
    top_labels = np.take_along_axis(labels, order, axis=-1)
    top_cover = np.take_along_axis(cover, order, axis=-1)
    top_labels = np.where(top_cover > 0.0, top_labels, -1)
    return top_labels, top_cover


def layer_channels(
    layer: str, names: list[str], labels: np.ndarray, cover: np.ndarray
) -> tuple[list[str], np.ndarray, dict[str, str]]:
    """Channel names, pixels (H, W, 2 * ranks) float32 and header attributes of one
    Cryptomatte layer; ``labels`` index ``names`` (-1: nothing)."""
    hashes = np.array([name_hash(n) for n in names] + [0], dtype=np.uint32)
    ids = hash_as_float(hashes[labels])  # -1 -> the trailing 0: id 0.0, coverage 0
    h, w, ranks = labels.shape
    pixels = np.empty((h, w, 2 * ranks), dtype=np.float32)
    pixels[..., 0::2] = ids
    pixels[..., 1::2] = cover
    channels = [f"{layer}{g:02d}.{c}" for g in range(ranks // 2) for c in "RGBA"]
    key = f"cryptomatte/{layer_key(layer)}"
    manifest = {n: f"{int(v):08x}" for n, v in zip(names, hashes[:-1], strict=True)}
    header = {
        f"{key}/name": layer,
        f"{key}/hash": "MurmurHash3_32",
        f"{key}/conversion": "uint32_to_float32",
        f"{key}/manifest": json.dumps(manifest, sort_keys=True),
    }
    return channels, pixels, header


def decode(channels: list[str], pixels: np.ndarray, header: dict, layer: str) -> dict[str, np.ndarray]:
    """Per name of the layer's manifest, its coverage image (H, W): what a
    compositor's Cryptomatte keyer extracts."""
    key = f"cryptomatte/{layer_key(layer)}"
    manifest = json.loads(header[f"{key}/manifest"])
    by_hash = {int(v, 16): n for n, v in manifest.items()}
    groups = sorted(
        {c.split(".")[0] for c in channels if c.startswith(layer) and c[len(layer) :][:2].isdigit()}
    )
    out = {n: np.zeros(pixels.shape[:2], np.float32) for n in manifest}
    for group in groups:
        idx = {c.split(".")[1]: i for i, c in enumerate(channels) if c.split(".")[0] == group}
        for id_channel, cover_channel in (("R", "G"), ("B", "A")):
            ids = np.ascontiguousarray(pixels[..., idx[id_channel]], dtype=np.float32).view(np.uint32)
            cover = pixels[..., idx[cover_channel]]
            for h in np.unique(ids[cover > 0]):
                out[by_hash[int(h)]] += np.where(ids == h, cover, 0.0)
    return out


def frame_layers(scene, frame) -> list[tuple[list[str], np.ndarray, dict]]:
    """The CryptoObject (prim paths) and CryptoMaterial (material paths) layers of a
    rendered frame, for ``image.write_exr(..., layers=...)``."""
    from celhair.render.renderer import id_materials, object_ids

    if frame.coverage_ids is None:
        return []
    ids = frame.coverage_ids
    prim_labels = object_ids(scene, ids)
    prim_names = [prim for _, _, prim in scene.ids]
    material_labels = np.where(ids == 0, -1, id_materials(scene)[ids])
    material_names = [m.path or "default" for m in scene.materials]
    out = []
    for layer, labels, names in (
        ("CryptoObject", prim_labels, prim_names),
        ("CryptoMaterial", material_labels, material_names),
    ):
        top, cover = ranked(labels, frame.coverage)
        out.append(layer_channels(layer, names, top, cover))
    return out
