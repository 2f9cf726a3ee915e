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

import numpy as np

DEPTH_JUMP = 0.03
CREASE_DEGREES = 60.0
SLOPE_JUMP_PX = 3.0
THIN_COVERAGE = 0.2


def apply_outlines(
    beauty: np.ndarray,
    depth: np.ndarray,
    normal: np.ndarray,
    position: np.ndarray,
    ids: np.ndarray,
    obj: np.ndarray,
    material: np.ndarray,
    settings: list[tuple[bool, float, np.ndarray]],
    *,
    pixel_angle: float,
    camera_origin: np.ndarray,
    coverage_ids: np.ndarray | None = None,
    coverage: np.ndarray | None = None,
    id_material: np.ndarray | None = None,
    threads: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Composite outlines over the premultiplied RGBA ``beauty`` in place (in C++, the
    GIL released); returns the coverage (H, W) and, per pixel, the id of the edge
    pixel whose line covers it. ``obj``: per pixel the prim index (-1 empty);
    ``settings[m]`` = (enabled, width px, linear RGB) of material m; ``pixel_angle``:
    a pixel's footprint per unit depth. The samples' ``coverage_ids``/``coverage``
    (more than one sample per pixel) with ``id_material`` (per id, its material
    index) add the edges of thin tips."""
    from celhair._core import render as core

    return core.outlines(
        beauty,
        depth,
        normal,
        position,
        ids,
        np.ascontiguousarray(obj, dtype=np.int64),
        material,
        [bool(enabled) for enabled, _, _ in settings],
        [float(width) for _, width, _ in settings],
        np.array([rgb for _, _, rgb in settings], dtype=np.float32).reshape(-1, 3),
        depth_jump=DEPTH_JUMP,
        crease_degrees=CREASE_DEGREES,
        slope_jump=SLOPE_JUMP_PX * float(pixel_angle),
        camera_origin=np.ascontiguousarray(camera_origin, dtype=np.float32),
        thin_coverage=THIN_COVERAGE,
        coverage_ids=coverage_ids,
        coverage=coverage,
        id_material=None if id_material is None else np.ascontiguousarray(id_material, dtype=np.int64),
        threads=threads,
    )
