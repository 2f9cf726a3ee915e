"""Where the editor's layer goes in a stage's layer stack.

The edit layer sits directly above the groom (the layer that ``def``-ines the
skeleton prims): weaker than any simulation layer, so a simulated shot still
plays its time samples, and stronger than the groom, so edits win over it. The
one change to a layer the user gave is one relative entry in the
``subLayerPaths`` of the layer that sublayers the groom, just before the
groom's entry. When the groom is the stage's root layer itself (a groom opened
directly), nothing sublayers it: the edit layer then sublayers the groom and
becomes the stage's root instead.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from pxr import Sdf, Usd

from celhair.errors import CelHairError
from celhair.schemas.skeleton import skeleton_prims
from celhair.usd_specs import add_overlay, copy_stage_metadata


@dataclasses.dataclass
class Placement:
    """The groom layer and the layer whose subLayerPaths gets the edit layer's entry
    (None when the groom is the root and the edit layer sublayers it)."""

    groom: Sdf.Layer
    parent: Sdf.Layer | None


def groom_layer(stage: Usd.Stage, file: str) -> Sdf.Layer:
    """The layer holding the ``def`` spec of the stage's first skeleton prim."""
    prims = skeleton_prims(stage)
    if not prims:
        raise CelHairError(
            "has no skeleton prims (BasisCurves with CelHairBlobbyAPI)",
            file=file,
            fix="open a groom or a shot that sublayers one (celhair example side-tail, celhair import)",
        )
    for spec in prims[0].GetPrimStack():
        if spec.specifier == Sdf.SpecifierDef and spec.typeName:
            return spec.layer
    raise CelHairError("the skeleton prim has no def spec", file=file, prim=str(prims[0].GetPath()))


def _resolved(layer: Sdf.Layer, entry: str) -> str:
    return os.path.normpath(Sdf.ComputeAssetPathRelativeToLayer(layer, entry))


def find_placement(stage: Usd.Stage, file: str) -> Placement:
    """Find the groom and the layer of the root layer stack that sublayers it."""
    groom = groom_layer(stage, file)
    target = os.path.normpath(groom.realPath or groom.identifier)
    if groom == stage.GetRootLayer():
        return Placement(groom, None)
    for layer in stage.GetLayerStack(includeSessionLayers=False):
        for entry in layer.subLayerPaths:
            if _resolved(layer, entry) == target:
                return Placement(groom, layer)
    raise CelHairError(
        "the groom is not a sublayer of the shot's layer stack (it is referenced or payloaded)",
        file=groom.identifier,
        fix="sublayer the groom into the shot, or open the groom itself",
    )


def new_layer_like(stage: Usd.Stage, path: Path, doc: str) -> Sdf.Layer:
    """An empty layer at ``path`` (not yet written) carrying the stage's metadata
    (``usd_specs.copy_stage_metadata``; the default prim of the first layer of the
    stack that names one, so a wrapper shot without one still gives it)."""
    layer = Sdf.Layer.Find(str(path))  # left in memory by an earlier session that never saved
    if layer is not None:
        layer.Clear()
    else:
        layer = Sdf.Layer.New(Sdf.FileFormat.FindByExtension(path.suffix.lstrip(".") or "usda"), str(path))
    if layer is None:
        raise CelHairError(
            "cannot create the edit layer", file=path, fix="pass --layer a .usda or .usdc path"
        )
    default_prim = next(
        (
            source.defaultPrim
            for source in stage.GetLayerStack(includeSessionLayers=False)
            if source.HasDefaultPrim()
        ),
        None,
    )
    copy_stage_metadata(stage, layer, doc=doc, default_prim=default_prim)
    return layer


def insert_above(parent: Sdf.Layer, groom: Sdf.Layer, layer_path: Path) -> bool:
    """Insert ``layer_path``'s relative entry into ``parent.subLayerPaths`` directly
    above the groom's entry (in memory), unless it is a sublayer already."""
    return add_overlay(parent, layer_path, above=groom)
