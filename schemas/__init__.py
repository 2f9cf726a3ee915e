"""The celHair USD schema: tokens, plugin registration and validators.

``import celhair`` calls :func:`register_plugin`, so Python users need no
environment variable. Other USD sessions (usdview, usdchecker, DCCs) find the
plugin and the CelHairToon shader definition through the line ``celhair env``
prints (one line)::

    PXR_PLUGINPATH_NAME=/path/to/celhair/schemas
    PXR_SDR_FS_PLUGIN_SEARCH_PATHS=/path/to/celhair/schemas/shaders
    PXR_SDR_FS_PLUGIN_ALLOWED_EXTS=usda
"""

from __future__ import annotations

from pathlib import Path

from pxr import Plug

PLUGIN_DIR = Path(__file__).resolve().parent

# Schema and property names, as written in schema.usda.
BLOBBY_API = "CelHairBlobbyAPI"
RADIUS = "primvars:celhair:radius"
WEIGHT = "primvars:celhair:weight"
THRESHOLD = "celhair:threshold"
KERNEL = "celhair:kernel"
SPLINE = "celhair:spline"

KERNELS = ("piecewiseQuadratic",)
SPLINES = ("naturalCubic", "catmullRom", "linear")
DEFAULT_THRESHOLD = 0.5

_registered = False


def register_plugin() -> None:
    """Register the schema plugin with USD's plugin registry (idempotent).

    Must run before the first stage is opened in the process: USD builds its
    schema registry once, on first use.
    """
    global _registered
    if _registered:
        return
    Plug.Registry().RegisterPlugins(str(PLUGIN_DIR))
    from celhair.schemas import shader_defs, validators

    validators.register()
    shader_defs.register_shader_definitions()
    _registered = True


def plugin_environment() -> dict[str, str]:
    """The environment variables that make other USD sessions load this plugin and
    find its shader definitions (USD's filesystem Sdr discovery)."""
    return {
        "PXR_PLUGINPATH_NAME": str(PLUGIN_DIR),
        "PXR_SDR_FS_PLUGIN_SEARCH_PATHS": str(PLUGIN_DIR / "shaders"),
        "PXR_SDR_FS_PLUGIN_ALLOWED_EXTS": "usda",
    }


def plugin_path_line() -> str:
    """The environment line (``NAME=value`` pairs) that ``celhair env`` prints."""
    return " ".join(f"{k}={v}" for k, v in plugin_environment().items())
