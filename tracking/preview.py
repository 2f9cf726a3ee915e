"""Preview images of a capture (figure 11, right): the depth image in grey, nearer
brighter, fingertip region 1 red and region 2 blue, rejected regions dim yellow,
tip centres as green crosses and the stroke in progress as a white line through
its nodes' projections. Written as 8-bit RGB PNG through OpenImageIO."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from celhair.errors import CelHairError
from celhair.fileio import atomic_output
from celhair.tracking.depth_frame import DepthFrame
from celhair.tracking.fingertips import REJECTED_LABEL, Detection

REGION_COLOURS = {1: (1.0, 0.2, 0.2), 2: (0.2, 0.5, 1.0), REJECTED_LABEL: (0.55, 0.5, 0.1)}


def _draw_cross(rgb: np.ndarray, u: float, v: float, size: int, colour) -> None:
    h, w, _ = rgb.shape
    ui, vi = int(round(u)), int(round(v))
    if 0 <= vi < h:
        rgb[vi, max(ui - size, 0) : min(ui + size + 1, w)] = colour
    if 0 <= ui < w:
        rgb[max(vi - size, 0) : min(vi + size + 1, h), ui] = colour


def _draw_polyline(rgb: np.ndarray, pixels: np.ndarray, colour) -> None:
    h, w, _ = rgb.shape
    if len(pixels) == 1:
        _draw_cross(rgb, pixels[0, 0], pixels[0, 1], 2, colour)
        return
    for a, b in zip(pixels[:-1], pixels[1:], strict=False):
        n = int(np.ceil(np.abs(b - a).max())) + 1
        t = np.linspace(0.0, 1.0, n)[:, None]
        p = np.round(a + (b - a) * t).astype(int)
        ok = (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)
        rgb[p[ok, 1], p[ok, 0]] = colour


def render_preview(
    frame: DepthFrame,
    detection: Detection,
    stroke_camera_points: list[np.ndarray] | None = None,
    near: float = 0.3,
    far: float = 1.5,
) -> np.ndarray:
    """(H, W, 3) uint8 preview of one frame."""
    d = frame.depth
    valid = frame.valid()
    grey = np.where(valid, np.clip((far - np.nan_to_num(d)) / (far - near), 0.0, 1.0) * 0.8 + 0.1, 0.0)
    rgb = np.repeat(grey[..., None], 3, axis=2).astype(np.float32)
    for label, colour in REGION_COLOURS.items():
        mask = detection.labels == label
        rgb[mask] = 0.35 * rgb[mask] + 0.65 * np.asarray(colour, dtype=np.float32)
    if stroke_camera_points:
        pixels = frame.intrinsics.project(np.array(stroke_camera_points))
        _draw_polyline(rgb, pixels, (1.0, 1.0, 1.0))
    for tip in detection.tips:
        _draw_cross(rgb, tip.pixel[0], tip.pixel[1], 6, (0.1, 1.0, 0.1))
    return (rgb * 255.0 + 0.5).astype(np.uint8)


def write_png(image: np.ndarray, path: str | Path) -> Path:
    """Write an (H, W, 3) uint8 image as PNG, atomically."""
    import OpenImageIO as oiio

    path = Path(path)
    h, w, c = image.shape
    with atomic_output(path) as temp:
        out = oiio.ImageOutput.create(str(temp))
        if out is None or not out.open(str(temp), oiio.ImageSpec(w, h, c, oiio.UINT8)):
            raise CelHairError(f"cannot write a PNG ({oiio.geterror()})", file=path, fix="check the folder")
        ok = out.write_image(np.ascontiguousarray(image))
        out.close()
        if not ok:
            raise CelHairError("could not write the preview", file=path, fix="check free disk space")
    return path
