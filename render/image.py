"""Image files through OpenImageIO: the multi-channel EXR of a frame and its PNG
preview.

EXR channels (half float unless noted), premultiplied scene-linear beauty:

========================================  ============================================
channels                                  holds
========================================  ============================================
R G B A                                   beauty (outlines included), alpha = coverage
I_specular I_diffuse I_latitude           the shading intensities of eqs. 18-23
I_longitude                               (figure 7), pixel-centre samples
N.X N.Y N.Z                               outward unit normal, world space
P.X P.Y P.Z                               position, world space (float)
Z                                         camera-space depth (float; EMPTY_DEPTH where
                                          empty: finite, so differences stay finite)
id                                        hair curve / surface prim id (float, exact
                                          integers; 0 where empty)
outline                                   outline coverage
CryptoObject00.RGBA CryptoObject01.RGBA   Cryptomatte 1.2 (render/cryptomatte.py): 4
CryptoMaterial00.RGBA ...                 ranks of (id hash, coverage) of prims and of
                                          materials (float)
========================================  ============================================

The colour space of the beauty is named twice: ``oiio:ColorSpace`` (the OCIO
scene-linear space's name, e.g. ``ACEScg``) and the standard ``chromaticities``
(CIE xy of its primaries and white point).

Metadata: ``celhair:version``, ``celhair:stage``, ``celhair:frame``,
``celhair:camera``, ``celhair:mode``, ``celhair:spp``, ``celhair:resolution``,
``celhair:renderSettings``, ``celhair:ocio``, ``celhair:head``, ``celhair:ids``
(JSON: first id, count, prim), ``celhair:materials`` (JSON), ``celhair:emptyDepth``,
the Cryptomatte manifests, the standard ``worldToCamera`` matrix and ``Software``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from celhair.errors import CelHairError
from celhair.fileio import atomic_output

EMPTY_DEPTH = 1.0e10  # Z where no surface was hit

AOVS = {
    "specular": (("I_specular",), "half"),
    "diffuse": (("I_diffuse",), "half"),
    "latitude": (("I_latitude",), "half"),
    "longitude": (("I_longitude",), "half"),
    "N": (("N.X", "N.Y", "N.Z"), "half"),
    "P": (("P.X", "P.Y", "P.Z"), "float"),
    "depth": (("Z",), "float"),
    "id": (("id",), "float"),
    "outline": (("outline",), "half"),
}


def _aov_data(frame, name: str) -> np.ndarray:
    return {
        "specular": lambda: frame.intensity[..., 0:1],
        "diffuse": lambda: frame.intensity[..., 1:2],
        "latitude": lambda: frame.intensity[..., 2:3],
        "longitude": lambda: frame.intensity[..., 3:4],
        "N": lambda: frame.normal,
        "P": lambda: frame.position,
        "depth": lambda: np.where(np.isfinite(frame.depth), frame.depth, EMPTY_DEPTH)[..., None],
        "id": lambda: frame.ids[..., None].astype(np.float32),
        "outline": lambda: frame.outline[..., None],
    }[name]()


def _write(buf: oiio.ImageBuf, target: Path, formats: tuple[str, ...]) -> None:
    buf.set_write_format(tuple(oiio.TypeDesc(f) for f in formats))
    with atomic_output(target) as temp:
        # OIIO picks the format from the extension; the temp name keeps it.
        if not buf.write(str(temp)):
            raise CelHairError(
                f"OpenImageIO could not write the image ({buf.geterror()})",
                file=target,
                fix="check the output path and free disk space",
            )
    # The temporary file was private (mkstemp); give the image the usual permissions.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(target, 0o666 & ~umask)


def write_exr(
    frame,
    target: str | Path,
    metadata: dict,
    aovs: tuple[str, ...] = tuple(AOVS),
    layers: list[tuple[list[str], np.ndarray, dict]] = (),
) -> Path:
    """Write a frame's beauty, the chosen AOVs and extra float ``layers`` (channel
    names, pixels (H, W, C), header attributes: the Cryptomatte layers) to a
    multi-channel EXR, atomically."""
    target = Path(target)
    h, w = frame.depth.shape
    planes = [frame.beauty]
    names = ["R", "G", "B", "A"]
    formats = ["half"] * 4
    metadata = {**metadata, "celhair:emptyDepth": EMPTY_DEPTH}
    for name in aovs:
        channels, fmt = AOVS[name]
        planes.append(_aov_data(frame, name).astype(np.float32))
        names += channels
        formats += [fmt] * len(channels)
    for channels, pixels, header in layers:
        planes.append(pixels.astype(np.float32))
        names += channels
        formats += ["float"] * len(channels)
        metadata.update(header)
    pixels = np.ascontiguousarray(np.concatenate(planes, axis=-1), dtype=np.float32)
    spec = oiio.ImageSpec(w, h, len(names), "float")
    spec.channelnames = tuple(names)
    spec.alpha_channel = 3
    spec.z_channel = names.index("Z") if "Z" in names else -1
    spec.attribute("compression", "zip")
    for key, value in metadata.items():
        if isinstance(value, np.ndarray) and value.shape == (4, 4):
            spec.attribute(key, oiio.TypeDesc("matrix"), tuple(float(v) for v in value.reshape(-1)))
        elif key == "chromaticities":
            spec.attribute(key, oiio.TypeDesc("float[8]"), tuple(float(v) for v in value))
        elif isinstance(value, float | np.floating):
            spec.attribute(key, float(value))
        elif isinstance(value, int | np.integer):
            spec.attribute(key, int(value))
        else:
            spec.attribute(key, value if isinstance(value, str) else json.dumps(value))
    buf = oiio.ImageBuf(spec)
    buf.set_pixels(oiio.ROI(), pixels)
    _write(buf, target, tuple(formats))
    return target


def display_rgb(beauty: np.ndarray, colour, threads: int = 0) -> np.ndarray:
    """Straight display-encoded RGB (H, W, 3) float32 of a premultiplied scene-linear
    beauty, unclipped: un-premultiplied in C++ and through OCIO (on ``threads``
    threads, 0: every CPU), neither holding the GIL."""
    from celhair._core import render as core

    return colour.to_display_in_place(
        core.unpremultiply(np.ascontiguousarray(beauty, np.float32), threads), threads
    )


def display_pixels(beauty: np.ndarray, colour) -> np.ndarray:
    """RGBA float (H, W, 4) in the display encoding: un-premultiplied, through OCIO."""
    rgb = display_rgb(beauty, colour)
    return np.clip(np.concatenate([rgb, beauty[..., 3:4]], axis=-1), 0.0, 1.0).astype(np.float32)


# A palette of up to this share of a frame's pixels goes through OCIO once a colour.
PALETTE_SHARE = 1 / 8


def display_rgba8(beauty: np.ndarray, colour, threads: int = 0) -> np.ndarray:
    """8-bit RGBA (H, W, 4) in the display encoding, straight alpha (the viewport's image),
    equal to ``to_rgba8(display_rgb(...))`` byte for byte (tested). A toon-shaded frame
    holds a few distinct colours (the side tail at 960x540: 14): they go through OCIO
    once each and the pixels take theirs by index (OCIO's CPU processor works pixel by
    pixel, so a colour's value does not depend on where it is). Frames with more
    colours than ``PALETTE_SHARE`` of their pixels (many samples a pixel, soft edges)
    go un-premultiplied through OCIO's 8-bit display processor in one pass over RGBA
    scanlines, the alpha written after it."""
    from celhair._core import render as core

    beauty = np.ascontiguousarray(beauty, np.float32)
    h, w = beauty.shape[:2]
    found = core.straight_palette(beauty, max(256, int(h * w * PALETTE_SHARE)))
    if found is not None:
        index, palette = found
        rgb = colour.to_display(palette[None, :, :3])
        return core.gather_rgba8(index, core.to_rgba8(rgb, palette[None], 1)[0], threads)
    rgba8 = colour.to_display_rgba8(core.unpremultiply_rgba(beauty, threads), threads)
    core.set_alpha8(rgba8, beauty, threads)
    return rgba8


def write_png(frame, target: str | Path, colour) -> Path:
    """Write the beauty as an 8-bit RGBA PNG through the OCIO display view, atomically."""
    target = Path(target)
    pixels = np.ascontiguousarray(display_pixels(frame.beauty, colour))
    h, w = pixels.shape[:2]
    spec = oiio.ImageSpec(w, h, 4, "uint8")
    spec.alpha_channel = 3
    spec.attribute("oiio:ColorSpace", "sRGB")
    spec.attribute("oiio:UnassociatedAlpha", 1)
    buf = oiio.ImageBuf(spec)
    buf.set_pixels(oiio.ROI(), pixels)
    _write(buf, target, ("uint8",) * 4)
    return target


def read_image(path: str | Path) -> tuple[np.ndarray, oiio.ImageSpec]:
    """Pixels (H, W, C) float32 and spec of an image, with one-line errors."""
    path = Path(path)
    if not path.is_file():
        raise CelHairError("no such image", file=path, fix="check the path")
    buf = oiio.ImageBuf(str(path))
    if buf.has_error:
        raise CelHairError(
            f"OpenImageIO cannot read it ({buf.geterror().splitlines()[0]})",
            file=path,
            fix="pass an image OpenImageIO reads (EXR, PNG, TIFF, ...)",
        )
    return buf.get_pixels(oiio.FLOAT), buf.spec()
