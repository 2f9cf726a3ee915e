"""celhair's shader definitions (``shaderDefs.usda``) in USD's shader registry.

UsdShade's validator ``usdShadeValidators:ShaderSdrCompliance`` looks every
``info:id`` up in Sdr and checks input types against the definition, so a
material using ``CelHairToon`` validates only once the definition is
registered. :func:`register_shader_definitions` does that (``import celhair``
calls it); it is idempotent.
"""

from __future__ import annotations

from pathlib import Path

from pxr import Sdr, Usd, UsdShade

SHADER_DEFS = Path(__file__).resolve().parent / "shaderDefs.usda"
TOON_SHADER_ID = "CelHairToon"

_registered = False


def register_shader_definitions() -> None:
    """Add every Shader prim of ``shaderDefs.usda`` to the Sdr registry (once)."""
    global _registered
    if _registered:
        return
    registry = Sdr.Registry()
    if registry.GetShaderNodeByIdentifier(TOON_SHADER_ID) is None:
        stage = Usd.Stage.Open(str(SHADER_DEFS))
        for prim in stage.GetPseudoRoot().GetChildren():
            shader = UsdShade.Shader(prim)
            if not shader:
                continue
            for result in UsdShade.ShaderDefUtils.GetDiscoveryResults(shader, str(SHADER_DEFS)):
                registry.AddDiscoveryResult(result)
    _registered = True
