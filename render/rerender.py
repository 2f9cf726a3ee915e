"""Re-rendering a frame after an edit of its hair: march again only the 4x4 tiles
whose rays may reach what the edit changed, and copy every other tile's march
buffers from the frame before.

A field's value changes only within the support of the curves an edit changed, and
a ray marches a span only where it crosses that span's box (the Embree bounds of
``HairLayer.span_bounds``). A ray that crosses none of the changed curves' boxes,
before the edit or after it, meets the same spans with the same capsules and finds
the same surfaces, so its march is the same bit for bit, provided all else about the
frame is the same: camera, size, lights, head frame, materials, meshes, options,
and each layer's march chunk (the mean capsule diameter, which a radius edit moves).
``plan`` checks all that and returns the tiles to march, or None for a whole
render. Only 1 spp frames without id coverage qualify (the viewport's); the
finishing passes (shade clean-up, outlines) then run over the whole frame as ever.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from celhair.render.camera import PinholeCamera
from celhair.render.renderer import RenderOptions, changed_curves
from celhair.render.scene import RenderScene

TILE = 4  # pixels a side of the marcher's tiles (renderer.hpp, kTile)
MARGIN_PX = 1.0  # slack around a box's projection, far above the projection's rounding


@dataclasses.dataclass
class MarchRecord:
    """What a frame's march left for the next: its raw march buffers (render_frame's
    ``FrameImage.march``, before the finishing passes) and what they were rendered
    from (the layers and surfaces as built)."""

    buffers: dict[str, np.ndarray]
    scene: RenderScene
    options: RenderOptions
    layers: list
    surfaces: object


def dirty_tiles(camera: PinholeCamera, width: int, height: int, boxes: np.ndarray) -> np.ndarray:
    """(tiles_y, tiles_x) bool: the tiles with a pixel whose centre ray may cross one of
    ``boxes`` (M, 2, 3) (lo, hi): those holding the bounding rectangle of a box's
    projected corners, grown by MARGIN_PX; every tile where a corner is not in front
    of the camera."""
    tiles = np.zeros(((height + TILE - 1) // TILE, (width + TILE - 1) // TILE), bool)
    if len(boxes) == 0:
        return tiles
    lo, hi = boxes[:, 0, :].astype(np.float64), boxes[:, 1, :].astype(np.float64)
    corners = np.stack(
        [np.where(np.array([i & 1, i & 2, i & 4], bool), hi, lo) for i in range(8)], axis=1
    )  # (M, 8, 3)
    depth = -((corners - camera.origin) @ camera.back)
    if not np.all(depth > 1e-6 * max(1.0, float(np.abs(corners).max()))):
        tiles[:] = True  # a box reaches behind the camera's plane: its projection is unbounded
        return tiles
    xy = camera.project(corners.reshape(-1, 3), width, height).reshape(-1, 8, 2)
    # pixel p's centre ray projects to p + 0.5
    first = np.floor(xy.min(axis=1) - 0.5 - MARGIN_PX).astype(np.int64)
    last = np.ceil(xy.max(axis=1) - 0.5 + MARGIN_PX).astype(np.int64)
    first = np.maximum(first, 0)
    last = np.minimum(last, [width - 1, height - 1])
    for (x0, y0), (x1, y1) in zip(first, last, strict=True):
        if x0 <= x1 and y0 <= y1:
            tiles[y0 // TILE : y1 // TILE + 1, x0 // TILE : x1 // TILE + 1] = True
    return tiles


def _same_frame(a: RenderScene, b: RenderScene) -> bool:
    """Whether two scenes differ in their hair arrays at most."""
    ca, cb = a.camera, b.camera
    same_camera = all(
        np.array_equal(getattr(ca, f), getattr(cb, f))
        for f in ("origin", "right", "up", "back", "tan_x", "tan_y", "offset_x", "offset_y", "near", "far")
    )
    return (
        same_camera
        and (a.width, a.height) == (b.width, b.height)
        and np.array_equal(a.lights, b.lights)
        and np.array_equal(a.head, b.head)
        and a.materials == b.materials
        and a.ids == b.ids
        and len(a.hair) == len(b.hair)
        and all(
            (h.prims, h.id_base, h.spline, h.threshold) == (g.prims, g.id_base, g.spline, g.threshold)
            and np.array_equal(h.curve_material, g.curve_material)
            for h, g in zip(a.hair, b.hair, strict=True)
        )
    )


def plan(
    previous: MarchRecord | None, scene: RenderScene, options: RenderOptions, layers: list, surfaces
) -> np.ndarray | None:
    """The tiles to march for ``scene`` (its layers and surfaces built) from the
    frame ``previous`` recorded, or None where a whole render is needed."""
    if previous is None or options.spp != 1 or options.cryptomatte:
        return None
    if options != previous.options or surfaces is not previous.surfaces:
        return None
    if not _same_frame(previous.scene, scene):
        return None
    boxes = []
    pairs = zip(previous.scene.hair, scene.hair, previous.layers, layers, strict=True)
    for old_hair, hair, old, new in pairs:
        if new is old:
            continue
        if old.span_count != new.span_count or old.chunk != new.chunk:
            return None
        changed = changed_curves(old_hair, hair)
        if changed is None:
            return None
        touched = np.isin(new.span_curves, changed)
        if not np.array_equal(touched, np.isin(old.span_curves, changed)):
            return None
        boxes += [old.span_bounds[touched], new.span_bounds[touched]]
    changed_boxes = np.concatenate(boxes) if boxes else np.empty((0, 2, 3), np.float32)
    return dirty_tiles(scene.camera, scene.width, scene.height, changed_boxes)
