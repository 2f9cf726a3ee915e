"""The numpy formulation of the finishing passes that render/cpp/post_process.cpp
runs: the tests' oracle, which the C++ matches bit for bit (tests/render/test_post_process.py).
Thresholds come from the modules that document them."""

from __future__ import annotations

import math

import numpy as np

from celhair.render.outlines import CREASE_DEGREES, DEPTH_JUMP, SLOPE_JUMP_PX, THIN_COVERAGE
from celhair.render.shade_regions import MIN_REGION, _interior, _small_interior_regions, lit_classes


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


def clean_shade_regions(
    beauty: np.ndarray, intensity: np.ndarray, material: np.ndarray, materials
) -> np.ndarray:
    """Recolour small interior lit/shade specks in place (premultiplied ``beauty``);
    ``materials`` are the marcher's ToonMaterial values (t_specular, t_diffuse,
    c_specular, c_diffuse, c_shade; scene linear). Returns the lit classes after."""
    lit = lit_classes(intensity, material, [m.t_diffuse for m in materials])
    flipped = np.zeros_like(lit)
    for m, toon in enumerate(materials):
        mine = material == m
        if not mine.any():
            continue
        c_specular = np.asarray(toon.c_specular, dtype=np.float32)
        interior = _interior(material, m, None)
        for cls, colour in ((mine & ~lit, toon.c_diffuse), (mine & lit, toon.c_shade)):
            flip = _small_interior_regions(cls, interior, MIN_REGION)
            if not flip.any():
                continue
            colour = np.asarray(colour, dtype=np.float32)
            highlight = (intensity[..., 0] > toon.t_specular)[flip][:, None]
            alpha = beauty[..., 3][flip][:, None]
            beauty[..., :3][flip] = alpha * (colour[None, :] + np.where(highlight, c_specular[None, :], 0.0))
            flipped |= flip
    return lit ^ flipped


def fold_outlines(ids: np.ndarray, cover: np.ndarray, outline: np.ndarray, owner: np.ndarray) -> None:
    """Composite outline coverage into the per-pixel (id, coverage) slots in place,
    as the beauty's alpha is: every slot scales by (1 - c) and c goes to the
    ``owner`` id's slot (a free one, else the smallest)."""
    c = outline.astype(np.float32)
    cover *= (1.0 - c)[..., None]
    ys, xs = np.nonzero(c > 0.0)
    if not len(ys):
        return
    slot_ids, slot_cover, who = ids[ys, xs], cover[ys, xs], owner[ys, xs]
    same = slot_ids == who[:, None]
    free = slot_ids == 0
    slot = np.where(
        same.any(axis=1),
        same.argmax(axis=1),
        np.where(free.any(axis=1), free.argmax(axis=1), slot_cover.argmin(axis=1)),
    )
    rows = np.arange(len(ys))
    replaced = ~same[rows, slot]
    slot_cover[rows[replaced], slot[replaced]] = 0.0
    slot_ids[rows, slot] = who
    slot_cover[rows, slot] += c[ys, xs]
    ids[ys, xs], cover[ys, xs] = slot_ids, slot_cover


def display_rgba8(beauty: np.ndarray, colour) -> np.ndarray:
    """The viewport's 8-bit display image as numpy made it."""
    alpha = beauty[..., 3:4]
    with np.errstate(invalid="ignore", divide="ignore"):
        straight = np.where(alpha > 0, beauty[..., :3] / np.maximum(alpha, 1e-12), 0.0)
    rgb = colour.to_display(straight.astype(np.float32))
    pixels = np.clip(np.concatenate([rgb, alpha], axis=-1), 0.0, 1.0).astype(np.float32)
    return (pixels * 255.0 + 0.5).astype(np.uint8)
