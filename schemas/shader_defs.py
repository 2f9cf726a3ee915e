"""celhair's shader definitions (``schemas/shaders/<id>.usda``) in USD's shader registry.

UsdShade's validator ``usdShadeValidators:ShaderSdrCompliance`` looks every
``info:id`` up in Sdr and checks input types against the definition, so a
material using ``CelHairToon`` validates only once the definition is
registered. Two ways in:

- other USD sessions (usdview, usdchecker, DCCs): USD's filesystem discovery
  plugin reads ``PXR_SDR_FS_PLUGIN_SEARCH_PATHS`` (this folder) and
  ``PXR_SDR_FS_PLUGIN_ALLOWED_EXTS`` (``usda``), which ``celhair env`` prints;
  it names each node after its file, hence one definition per file;
- this process: :func:`register_shader_definitions` (``import celhair`` calls
  it; idempotent) adds the same files' results to the registry.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Sdf, Sdr, Usd, UsdShade

SHADERS_DIR = Path(__file__).resolve().parent / "shaders"
TOON_SHADER_ID = "CelHairToon"
SHADER_DEFS = SHADERS_DIR / f"{TOON_SHADER_ID}.usda"

_registered = False


def register_shader_definitions() -> None:
    """Add the Shader prim of every ``shaders/*.usda`` to the Sdr registry (once)."""
    global _registered
    if _registered:
        return
    registry = Sdr.Registry()
    for path in sorted(SHADERS_DIR.glob("*.usda")):
        if registry.GetShaderNodeByIdentifier(path.stem) is not None:
            continue  # found by the filesystem discovery plugin
        stage = Usd.Stage.Open(str(path))
        for prim in stage.GetPseudoRoot().GetChildren():
            shader = UsdShade.Shader(prim)
            if not shader:
                continue
            for result in UsdShade.ShaderDefUtils.GetDiscoveryResults(shader, str(path)):
                registry.AddDiscoveryResult(result)
    _registered = True


def input_defaults(shader_id: str = TOON_SHADER_ID) -> dict[str, object]:
    """Each input's default as ``shaderDefs.usda`` defines it (the one source of a
    shader's defaults), keyed by the input's name without ``inputs:``; colours as
    tuples of floats. Float inputs are float32 in USD; they come back as the
    shortest decimal that reads back as the same float32 (0.95, not 0.949999988)."""
    layer = Sdf.Layer.FindOrOpen(str(SHADER_DEFS))
    spec = layer.GetPrimAtPath(f"/{shader_id}")

    def decimal(v: float) -> float:
        return float(str(np.float32(v)))

    out = {}
    for attr in spec.attributes:
        if attr.name.startswith("inputs:") and attr.default is not None:
            value = attr.default
            if isinstance(value, bool):
                out[attr.name.removeprefix("inputs:")] = value
            elif isinstance(value, float):
                out[attr.name.removeprefix("inputs:")] = decimal(value)
            else:
                out[attr.name.removeprefix("inputs:")] = tuple(decimal(v) for v in value)
    return out
