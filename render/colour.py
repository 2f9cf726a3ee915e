"""Colour management through OpenColorIO.

Authored colours (material inputs, displayColor) are sRGB-encoded; the renderer
works in the scene-linear space of an OCIO config (role ``scene_linear``) and
writes that into the EXR. The PNG preview goes back through the config's sRGB
display with its un-tone-mapped view, so a flat authored colour comes back as
authored (within 1/255).

The config is ``--ocio`` if given, else ``$OCIO``, else OCIO's built-in
``ocio://studio-config-latest``.
"""

from __future__ import annotations

import concurrent.futures
import functools
import os
import threading

import numpy as np
import PyOpenColorIO as ocio

from celhair.errors import CelHairError

DEFAULT_CONFIG = "ocio://studio-config-latest"
SRGB_NAMES = ("sRGB Encoded Rec.709 (sRGB)", "srgb_tx", "sRGB - Texture", "sRGB", "srgb")
DISPLAY_NAMES = ("sRGB - Display", "sRGB")
VIEW_NAMES = ("Un-tone-mapped", "Standard", "Raw")


# ACES2065-1 (AP0, the OCIO v2 aces_interchange role) to CIE XYZ (SMPTE ST 2065-1).
AP0_TO_XYZ = np.array(
    [
        [0.9525523959, 0.0, 0.0000936786],
        [0.3439664498, 0.7281660966, -0.0721325464],
        [0.0, 0.0, 1.0088251844],
    ]
)


def srgb_to_linear(rgb) -> np.ndarray:
    """sRGB-encoded colours (..., 3) -> linear Rec.709 (IEC 61966-2-1), the space
    UsdPreviewSurface and ``displayColor`` are read in by Storm, Blender and other
    Hydra renderers (independent of the render's OCIO config)."""
    c = np.asarray(rgb, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def config_name(override: str | None = None) -> str:
    """The config to use: ``override``, else $OCIO, else the built-in studio config."""
    return override or os.environ.get("OCIO") or DEFAULT_CONFIG


@functools.lru_cache(maxsize=8)
def _config(name: str) -> ocio.Config:
    try:
        return ocio.Config.CreateFromFile(name)
    except Exception as exc:  # OCIO raises its own Exception type
        raise CelHairError(
            f"OpenColorIO cannot load the config ({str(exc).splitlines()[0]})",
            file=name,
            fix="pass a valid config with --ocio or $OCIO, or unset $OCIO",
        ) from None


PARALLEL_PIXELS = 1 << 16  # below this a buffer goes through OCIO in one call
_POOLS: dict[int, concurrent.futures.ThreadPoolExecutor] = {}
_POOLS_LOCK = threading.Lock()


def _threads(requested: int) -> int:
    from celhair._core import thread_count

    return requested if requested > 0 else thread_count()


def _pool(workers: int) -> concurrent.futures.ThreadPoolExecutor:
    """One pool per size, kept for the process (display transforms come every frame)."""
    with _POOLS_LOCK:
        if workers not in _POOLS:
            _POOLS[workers] = concurrent.futures.ThreadPoolExecutor(
                workers, thread_name_prefix="celhair-ocio"
            )
        return _POOLS[workers]


class ColourPipeline:
    """sRGB authored colours -> scene linear, and scene linear -> sRGB display."""

    def __init__(self, name: str | None = None) -> None:
        self.name = config_name(name)
        self.config = _config(self.name)
        self.srgb = self._find_space(SRGB_NAMES, ocio.ROLE_COLOR_PICKING)
        linear = self.config.getColorSpace(ocio.ROLE_SCENE_LINEAR)
        if linear is None:
            raise CelHairError(
                "the OCIO config has no scene_linear role",
                file=self.name,
                fix="use a config that defines the scene_linear role",
            )
        self.linear = linear.getName()
        displays = list(self.config.getDisplays())
        self.display = next((d for d in DISPLAY_NAMES if d in displays), self.config.getDefaultDisplay())
        views = list(self.config.getViews(self.display))
        self.view = next((v for v in VIEW_NAMES if v in views), self.config.getDefaultView(self.display))
        self._to_linear = self.config.getProcessor(self.srgb, self.linear).getDefaultCPUProcessor()
        transform = ocio.DisplayViewTransform(src=self.linear, display=self.display, view=self.view)
        display = self.config.getProcessor(transform)
        self._to_display = display.getDefaultCPUProcessor()
        # The same transform with 8-bit output (OCIO clamps and rounds as to_rgba8 does).
        self._to_display8 = display.getOptimizedCPUProcessor(
            ocio.BIT_DEPTH_F32, ocio.BIT_DEPTH_UINT8, ocio.OPTIMIZATION_DEFAULT
        )

    def _find_space(self, names: tuple[str, ...], role: str) -> str:
        for name in names:
            space = self.config.getColorSpace(name)
            if space is not None:
                return space.getName()
        space = self.config.getColorSpace(role)
        if space is None:
            raise CelHairError(
                "the OCIO config has no sRGB colour space",
                file=self.name,
                fix="use a config with an sRGB texture space or a color_picking role",
            )
        return space.getName()

    def to_linear(self, rgb) -> np.ndarray:
        """sRGB-encoded colours (..., 3) -> scene-linear float32 (..., 3)."""
        arr = np.ascontiguousarray(np.asarray(rgb, dtype=np.float32).reshape(-1, 3))
        self._to_linear.applyRGB(arr)
        return arr.reshape(np.shape(rgb))

    def to_display(self, rgb: np.ndarray) -> np.ndarray:
        """Scene-linear colours (..., 3) -> display-encoded float32 (..., 3), unclipped."""
        arr = np.ascontiguousarray(np.asarray(rgb, dtype=np.float32).reshape(-1, 3)).copy()
        return self.to_display_in_place(arr).reshape(np.shape(rgb))

    def to_display_in_place(self, rgb: np.ndarray, threads: int = 0) -> np.ndarray:
        """Scene-linear float32 colours (C-contiguous, (..., 3)) -> display-encoded, in
        place; returns ``rgb``. OCIO's CPU processor runs on one thread and releases
        the GIL, so a large buffer goes through it in ``threads`` slices at once (0:
        every CPU the process may use): the same values, a 1080p frame 2.3x sooner on
        two cores."""
        flat = rgb.reshape(-1, 3)
        count = _threads(threads) if flat.shape[0] >= PARALLEL_PIXELS else 1
        if count == 1:
            self._to_display.applyRGB(rgb)
        else:
            list(_pool(count).map(self._to_display.applyRGB, np.array_split(flat, count)))
        return rgb

    def to_display_rgba8(self, straight: np.ndarray, threads: int = 0) -> np.ndarray:
        """Straight scene-linear RGBA float32 (H, W, 4) -> display-encoded 8-bit RGBA
        (H, W, 4): OCIO's processor with 8-bit output, in ``threads`` slices of rows at
        once as ``to_display_in_place``. Each channel equals the float transform clipped
        to [0, 1] and rounded half up (``to_rgba8``), in one pass over RGBA scanlines
        (OCIO's fastest layout) instead of an RGB pass and a conversion; the alpha is
        OCIO's copy of the input's, which a non-finite colour spoils
        (``image.display_rgba8`` writes it afresh)."""
        straight = np.ascontiguousarray(straight, np.float32)
        h, w = straight.shape[:2]
        out = np.empty((h, w, 4), np.uint8)
        count = min(_threads(threads) if h * w >= PARALLEL_PIXELS else 1, h)

        def apply(rows: tuple[int, int]) -> None:
            a, b = rows
            src = ocio.PackedImageDesc(straight[a:b], w, b - a, 4)
            dst = ocio.PackedImageDesc(out[a:b], w, b - a, 4, ocio.BIT_DEPTH_UINT8, 1, 4, 4 * w)
            self._to_display8.apply(src, dst)

        bounds = np.linspace(0, h, count + 1).round().astype(int)
        slices = list(zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True))
        if count == 1:
            apply(slices[0])
        else:
            list(_pool(count).map(apply, slices))
        return out

    def linear_chromaticities(self) -> tuple[float, ...] | None:
        """CIE xy of the scene-linear space's red, green, blue and white (the EXR
        ``chromaticities`` attribute), through the config's aces_interchange role;
        None when the config has no such role."""
        aces = self.config.getColorSpace("aces_interchange")
        if aces is None:
            return None
        to_aces = self.config.getProcessor(self.linear, aces.getName()).getDefaultCPUProcessor()
        rgbw = np.ascontiguousarray(np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], np.float32))
        to_aces.applyRGB(rgbw)
        xyz = rgbw.astype(np.float64) @ AP0_TO_XYZ.T
        xy = xyz[:, :2] / xyz.sum(axis=1, keepdims=True)
        return tuple(float(v) for v in xy.reshape(-1))

    def describe(self) -> str:
        return f"{self.name} ({self.linear} -> {self.display} / {self.view})"


@functools.lru_cache(maxsize=8)
def _shared(name: str) -> ColourPipeline:
    return ColourPipeline(name)


def shared_pipeline(name: str | None = None) -> ColourPipeline:
    """The process's pipeline for the config ``name`` resolves to (``config_name``, so
    $OCIO as it is at the call): built once, where a new one builds its OCIO
    processors again (~0.3 ms, a twentieth of a small frame's render). Its
    processors are immutable and may be applied from several threads at once."""
    return _shared(config_name(name))
