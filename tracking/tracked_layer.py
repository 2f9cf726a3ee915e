"""Authoring strokes into a layer of their own (``tracked.usda``).

The shot is opened under an anonymous wrapper layer whose sublayers are the
tracked layer (strongest) and the shot's root layer, so the composed stage sees
both while only the tracked layer is an edit target (``Usd.EditContext``); a copy
of the tracked layer already on disk is muted there. Strokes become prims
``<parent>/Stroke_NNNN`` (one skeleton curve each, numbered on from the highest
in the layer) under a ``Tracked`` Xform, default parent
``<the first skeleton's parent>/Tracked``. Saving writes the tracked layer
atomically, then -- unless told not to -- adds its path (relative to the shot)
to the front of the shot root layer's ``subLayerPaths``: the only change the
shot sees; every other layer is left alone. Without a shot the layer stands on
its own with ``/Tracked`` as its default prim.

``undo_last_stroke`` removes the highest-numbered stroke prim from the layer.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom

from celhair.errors import CelHairError
from celhair.fileio import export_layer, open_stage
from celhair.schemas.skeleton import Skeletons, skeleton_prims, write_skeletons
from celhair.usd_specs import add_overlay, copy_stage_metadata, sublayer_path

STROKE_NAME = re.compile(r"^Stroke_(\d+)$")
TRACKED = "Tracked"


def _open_layer_copy(path: Path) -> Sdf.Layer:
    """A fresh in-memory copy of a layer file (never a cached, possibly stale one)."""
    try:
        layer = Sdf.Layer.OpenAsAnonymous(str(path))
    except Exception as exc:  # Tf.ErrorException
        raise CelHairError(
            f"not a USD layer usd-core can read ({exc})".splitlines()[0],
            file=path,
            fix="pass a .usda/.usdc layer written by celhair track, or a new file name",
        ) from None
    if layer is None:
        raise CelHairError("not a USD layer usd-core can read", file=path, fix="pass a valid layer")
    return layer


def stroke_specs(layer: Sdf.Layer) -> list[tuple[int, Sdf.Path]]:
    """(number, path) of every Stroke_NNNN prim spec in the layer, sorted by number."""
    found: list[tuple[int, Sdf.Path]] = []

    def visit(path: Sdf.Path) -> None:
        if path.IsPrimPath():
            m = STROKE_NAME.match(path.name)
            if m:
                found.append((int(m.group(1)), path))

    layer.Traverse(Sdf.Path.absoluteRootPath, visit)
    return sorted(found)


class TrackedLayer:
    """The tracked layer, opened with (or without) the shot it belongs to."""

    def __init__(
        self,
        layer_path: str | os.PathLike[str],
        shot_path: str | os.PathLike[str] | None = None,
        *,
        parent: str | None = None,
        time: float | None = None,
    ) -> None:
        self.layer_path = Path(layer_path).absolute()
        self.shot_path = None if shot_path is None else Path(shot_path).absolute()
        if self.shot_path is not None and self.layer_path == self.shot_path:
            raise CelHairError(
                "the tracked layer is the shot itself",
                file=self.layer_path,
                fix="pass --layer another file, e.g. tracked.usda",
            )
        self.existed = self.layer_path.is_file()
        if self.existed:
            self.layer = _open_layer_copy(self.layer_path)
        else:
            self.layer = Sdf.Layer.CreateAnonymous("tracked.usda")
        shot = None
        if self.shot_path is not None:
            shot = open_stage(self.shot_path)  # clear errors for a bad shot
            self.meters_per_unit = UsdGeom.GetStageMetersPerUnit(shot)
            self.start_time = shot.GetStartTimeCode() if shot.HasAuthoredTimeCodeRange() else None
            wrapper = Sdf.Layer.CreateAnonymous("track-wrapper.usda")
            wrapper.subLayerPaths.append(self.layer.identifier)
            wrapper.subLayerPaths.append(str(self.shot_path))
            self.stage = Usd.Stage.Open(wrapper)
            self.stage.MuteLayer(str(self.layer_path))
            self._wrapper = wrapper
        else:
            self.meters_per_unit, self.start_time = 1.0, None
            self.stage = Usd.Stage.Open(self.layer)
        self.time = Usd.TimeCode(time if time is not None else (self.start_time or Usd.TimeCode.Default()))
        self.parent = Sdf.Path(parent or self._default_parent())
        if not self.parent.IsPrimPath():
            raise CelHairError(
                "--parent is not a prim path", prim=str(self.parent), fix="give e.g. /Character/Hair/Tracked"
            )
        if not self.existed:
            copy_stage_metadata(
                shot,
                self.layer,
                doc="Skeleton strokes authored by celhair track from depth-sensor fingertips.",
                default_prim=str(self.parent).split("/")[1],
            )

    # ---- set-up -----------------------------------------------------------------

    def _default_parent(self) -> str:
        if self.shot_path is None:
            return f"/{TRACKED}"
        for prim in skeleton_prims(self.stage):
            return str(prim.GetPath().GetParentPath().AppendChild(TRACKED))
        default = self.stage.GetDefaultPrim()
        return str(default.GetPath().AppendChild(TRACKED)) if default else f"/{TRACKED}"

    def parent_to_world(self) -> np.ndarray:
        """The parent's local-to-world matrix at the tracking time (identity if it is new)."""
        prim = self.stage.GetPrimAtPath(self.parent.GetParentPath())
        if not prim or self.parent.GetParentPath() == Sdf.Path.absoluteRootPath:
            return np.eye(4)
        return np.array(UsdGeom.XformCache(self.time).GetLocalToWorldTransform(prim), dtype=np.float64)

    # ---- strokes ----------------------------------------------------------------

    def next_number(self) -> int:
        specs = stroke_specs(self.layer)
        return (specs[-1][0] + 1) if specs else 1

    def add_strokes(self, skeletons: list[Skeletons]) -> list[str]:
        """Author skeletons (their paths are replaced by Stroke_NNNN under the parent)."""
        number = self.next_number()
        paths = []
        with Usd.EditContext(self.stage, self.layer):
            if not self.stage.GetPrimAtPath(self.parent):
                UsdGeom.Xform.Define(self.stage, self.parent)
            target = self.stage.GetEditTarget().GetLayer()
            named = []
            for k, sk in enumerate(skeletons):
                sk.path = str(self.parent.AppendChild(f"Stroke_{number + k:04d}"))
                named.append(sk)
                paths.append(sk.path)
            write_skeletons(target, named)
        return paths

    def undo_last_stroke(self) -> str:
        specs = stroke_specs(self.layer)
        if not specs:
            raise CelHairError(
                "the layer has no stroke to undo", file=self.layer_path, fix="track a stroke first"
            )
        _, path = specs[-1]
        parent = self.layer.GetPrimAtPath(path.GetParentPath())
        del parent.nameChildren[path.name]
        return str(path)

    # ---- saving -----------------------------------------------------------------

    def sublayer_entry(self) -> str:
        return sublayer_path(self.layer_path, self.shot_path)

    def save(self, *, sublayer: bool = True) -> bool:
        """Write the tracked layer; add it to the shot's sublayers. Returns whether the shot changed."""
        export_layer(self.layer, self.layer_path)
        if self.shot_path is None or not sublayer:
            return False
        root = _open_layer_copy(self.shot_path)
        if not add_overlay(root, self.layer_path, into_path=self.shot_path):
            return False
        export_layer(root, self.shot_path)
        cached = Sdf.Layer.Find(str(self.shot_path))
        if cached is not None:
            cached.Reload(force=True)
        return True
