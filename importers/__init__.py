"""Importers: real hair and anime rigs into CelHair grooms.

``celhair import FILE -o groom.usda`` reads, by content rather than by extension,

- Cem Yuksel ``.hair`` strand files (:mod:`celhair.importers.cem_hair`),
- USC-HairSalon ``.data`` strand files (:mod:`celhair.importers.hairsalon_data`),
- VRM 0.x / 1.0 spring-bone chains from glTF binary or ``.gltf`` + ``.bin``
  (:mod:`celhair.importers.gltf`, :mod:`celhair.importers.vrm_springs`),
- ``BasisCurves`` prims of another USD stage (:mod:`celhair.importers.usd_curves`),

turns strands into skeletons (:mod:`~celhair.importers.resample`,
:mod:`~celhair.importers.wisps`, :mod:`~celhair.importers.spacing`) and writes a
groom rooted at a head Xform (:mod:`celhair.importers.groom`).
"""

from __future__ import annotations

from celhair.importers.detect import detect_format
from celhair.importers.strands import Strands

__all__ = ["Strands", "detect_format"]
