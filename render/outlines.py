"""Outlines (beyond the paper): silhouette and wisp-boundary lines drawn where
neighbouring pixels' centre samples jump in depth, normal or object.

Between two 4-neighbours p, q an edge is found when they show different objects
(a hair prim, a mesh, or nothing), when their depths differ by more than
``DEPTH_JUMP`` of the nearer depth, or when their normals part by more than
``CREASE_DEGREES`` (where two wisps meet in a crease), or, given the camera,
when their depths differ by more than a continuous surface could:
``SLOPE_JUMP_PX`` pixel footprints times (1 + the flatter of the two surfaces'
depth slopes, tan of the angle between normal and view ray). That finds one
wisp passing just in front of another of the same prim, thin tips included,
while a smooth surface seen at a grazing angle (a steep slope) draws no line.
The line goes on the
nearer pixel; its material's ``outline_width`` (pixels) and ``outline_color``
set the line, which is drawn with a coverage that falls off linearly over the
last pixel (``clip(width / 2 + 0.5 - distance, 0, 1)``) and composited over the
beauty. A material with ``outline = false`` draws none.

Centre samples miss a tip thinner than a pixel, so its edges would come and go
(a dotted line that ends before the tip does). Given the pixels' sample coverage
(more than one sample per pixel), a pixel whose centre hit nothing but whose
samples cover at least ``THIN_COVERAGE`` of it, with no edge pixel among its 8
neighbours, is an edge pixel too, of the id covering most of it: the line keeps
its width to the end of the tip.
"""

from __future__ import annotations

import math

import numpy as np

DEPTH_JUMP = 0.03
CREASE_DEGREES = 60.0
SLOPE_JUMP_PX = 3.0
THIN_COVERAGE = 0.2


def edge_pixels(
    depth: np.ndarray,
    normal: np.ndarray,
    obj: np.ndarray,
    position: np.ndarray | None = None,
    pixel_angle: float | None = None,
    camera_origin: np.ndarray | None = None,
) -> np.ndarray:
    """Boolean (H, W): pixels on the near side of a depth, normal, object or (given
    ``position`` (H, W, 3), ``pixel_angle``, a pixel's footprint per unit depth, and
    ``camera_origin``) slope-relative depth jump."""
    edges = np.zeros(depth.shape, dtype=bool)
    cos_crease = math.cos(math.radians(CREASE_DEGREES))
    slope = None
    if position is not None:
        view = position - np.asarray(camera_origin, dtype=np.float32)
        view /= np.maximum(np.linalg.norm(view, axis=-1, keepdims=True), 1e-12)
        c = np.clip(np.abs(np.sum(normal * view, axis=-1)), 1e-3, 1.0)
        slope = np.sqrt(1.0 - c * c) / c
    for axis in (0, 1):
        a = [slice(None), slice(None)]
        b = [slice(None), slice(None)]
        a[axis], b[axis] = slice(None, -1), slice(1, None)
        a, b = tuple(a), tuple(b)
        za, zb = depth[a], depth[b]
        near = np.minimum(za, zb)
        with np.errstate(invalid="ignore"):
            jump = obj[a] != obj[b]
            both = np.isfinite(za) & np.isfinite(zb)
            jump |= both & (np.abs(za - zb) > DEPTH_JUMP * near)
            jump |= both & (np.sum(normal[a] * normal[b], axis=-1) < cos_crease)
            if slope is not None:
                allowed = SLOPE_JUMP_PX * pixel_angle * near * (1.0 + np.minimum(slope[a], slope[b]))
                jump |= both & (np.abs(za - zb) > allowed)
        a_near = za <= zb
        edges[a] |= jump & a_near
        edges[b] |= jump & ~a_near
    return edges & np.isfinite(depth)


def outline_coverage(
    edges: np.ndarray, width: float, labels: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """Coverage (H, W) of lines of ``width`` pixels centred on the edge pixels, and,
    given ``labels`` (H, W), the label of the edge pixel each line pixel takes its
    coverage from (else None)."""
    h, w = edges.shape
    cover = np.zeros((h, w), dtype=np.float32)
    owner = np.zeros((h, w), dtype=labels.dtype) if labels is not None else None
    reach = int(math.ceil(width / 2.0 + 0.5))
    for dy in range(-reach, reach + 1):
        for dx in range(-reach, reach + 1):
            c = width / 2.0 + 0.5 - math.hypot(dx, dy)
            if c <= 0.0:
                continue
            c = min(c, 1.0)
            shifted = np.zeros_like(edges)
            ys, yd = (slice(0, h - dy), slice(dy, h)) if dy >= 0 else (slice(-dy, h), slice(0, h + dy))
            xs, xd = (slice(0, w - dx), slice(dx, w)) if dx >= 0 else (slice(-dx, w), slice(0, w + dx))
            shifted[yd, xd] = edges[ys, xs]
            if owner is not None:
                take = shifted & (np.float32(c) > cover)
                moved = np.zeros_like(labels)
                moved[yd, xd] = labels[ys, xs]
                owner[take] = moved[take]
            np.maximum(cover, np.where(shifted, np.float32(c), np.float32(0)), out=cover)
    return cover, owner


def uncentred_ids(
    ids: np.ndarray, coverage_ids: np.ndarray, coverage: np.ndarray, min_coverage: float = THIN_COVERAGE
) -> np.ndarray:
    """Per pixel (H, W), the id covering most of it where its centre sample hit
    nothing and its samples (``coverage_ids``/``coverage``, (H, W, slots)) cover at
    least ``min_coverage`` of it; 0 elsewhere. These are thin tips between pixel
    centres."""
    best = np.argmax(coverage, axis=-1)[..., None]
    dominant = np.take_along_axis(coverage_ids, best, axis=-1)[..., 0]
    covered = coverage.sum(axis=-1) >= min_coverage
    return np.where((ids == 0) & covered, dominant, 0).astype(ids.dtype)


def thin_edge_pixels(edges: np.ndarray, thin_ids: np.ndarray) -> np.ndarray:
    """Boolean (H, W): the pixels of ``thin_ids`` (see ``uncentred_ids``) with no
    edge pixel among their 8 neighbours, where a line would otherwise have a gap."""
    near = outline_coverage(edges, 1.5)[0] > 0.0  # reaches the 4 neighbours
    return (thin_ids > 0) & ~near


def apply_outlines(
    beauty: np.ndarray,
    depth: np.ndarray,
    normal: np.ndarray,
    obj: np.ndarray,
    material: np.ndarray,
    settings: list[tuple[bool, float, np.ndarray]],
    ids: np.ndarray | None = None,
    position: np.ndarray | None = None,
    pixel_angle: float | None = None,
    camera_origin: np.ndarray | None = None,
    thin_ids: np.ndarray | None = None,
    id_material: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Composite outlines over the premultiplied RGBA ``beauty`` in place; returns the
    coverage (H, W) and, per pixel, the id (from ``ids``, pixel-centre ids; 0 when
    not given) of the edge pixel whose line covers it. ``settings[m]`` = (enabled,
    width px, linear RGB) of material m. ``thin_ids`` (``uncentred_ids``) with
    ``id_material`` (per id, its material index) add the edges of thin tips."""
    edges = edge_pixels(depth, normal, obj, position, pixel_angle, camera_origin)
    if thin_ids is not None:
        thin = thin_edge_pixels(edges, thin_ids)
        material = np.where(thin, id_material[thin_ids], material)
        if ids is not None:
            ids = np.where(thin, thin_ids, ids)
        edges |= thin
    total = np.zeros(depth.shape, dtype=np.float32)
    colour = np.zeros(depth.shape + (3,), dtype=np.float32)
    owner = np.zeros(depth.shape, dtype=np.uint32)
    for m, (enabled, width, rgb) in enumerate(settings):
        mine = edges & (material == m)
        if not enabled or not mine.any():
            continue
        cover, line_ids = outline_coverage(mine, width, ids)
        take = cover > total
        total[take] = cover[take]
        colour[take] = rgb
        if line_ids is not None:
            owner[take] = line_ids[take]
    c = total[..., None]
    beauty[..., :3] = beauty[..., :3] * (1.0 - c) + colour * c
    beauty[..., 3:4] = beauty[..., 3:4] * (1.0 - c) + c
    return total, owner
