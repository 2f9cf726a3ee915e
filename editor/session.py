"""The editing model of ``celhair edit``: a shot, its edit layer, a selection and an
undo history, with no window. The Qt window drives it; scripts use it headless::

    from celhair.editor import Session

    with Session("out/side-tail/shot.usda") as session:   # edit layer: edits.usda beside it
        session.select("/Character/Head/Hair/SideTail", curve=0, node=5)
        session.move((0.0, 0.0, 0.01))                     # world units
        session.set_radius(0.02)
        session.save()

Every edit goes through a ``Usd.EditTarget`` on the edit layer (placed directly
above the groom, see ``edit_layer.py``) as whole-array opinions on the edited
prims (``points``, ``extent``, ``widths``, radius, weight, counts), so stock
USD tools see them. Edits apply to the rest pose: points are read at the
default time code, transforms at the shot's start time code.

Undo keeps the edit layer's text before and after each step, so undoing
restores the layer byte for byte. Nothing is written until :meth:`save`, which
writes the edit layer atomically and, the first time, adds its one relative
sublayer entry to the layer that sublayers the groom.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import stat
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdShade, Vt

from celhair.editor.edit_layer import find_placement, insert_above, new_layer_like
from celhair.errors import CelHairError
from celhair.fileio import export_layer, open_stage
from celhair.procedurals.field import check_skeletons
from celhair.render.toon import COLOUR_INPUTS, toon_shader
from celhair.schemas import RADIUS, THRESHOLD, WEIGHT
from celhair.schemas.skeleton import Skeletons, points_extent, read_prim, skeleton_prims
from celhair.usd_specs import float_array, sublayer_path, vec3f_array
from celhair.xform import uniform_scale

DEFAULT_LAYER = "edits.usda"
REST = Usd.TimeCode.Default()
MATERIAL_INPUTS = ("t_specular", "t_diffuse", "c_specular", "c_diffuse", "c_shade", "outline")

NodeRef = tuple[str, int, int]  # (prim path, curve index, node index within the curve)


@dataclasses.dataclass
class Step:
    """One undoable step: snapshots of the edit layer before and after it (anonymous
    layers holding its content: taking one shares the arrays, where exporting the full
    head's edit layer as text takes milliseconds), and the layer's states then."""

    label: str
    before: Sdf.Layer
    after: Sdf.Layer
    before_state: int
    after_state: int


def _read_only(path: Path) -> bool:
    """Whether a file or folder is not writable, by access or by its mode bits (so a
    file the user made read-only counts as such even for root)."""
    return not os.access(path, os.W_OK) or not (path.stat().st_mode & (stat.S_IWUSR | stat.S_IWGRP))


class Session:
    """A shot opened for editing. See the module docstring.

    Parameters
    ----------
    path : path-like
        A shot (a stage that sublayers a groom, possibly a simulated shot) or a groom.
    layer : path-like, optional
        The edit layer; default ``edits.usda`` beside ``path``. Created in memory if
        absent (written by :meth:`save`).
    """

    def __init__(self, path: str | os.PathLike[str], layer: str | os.PathLike[str] | None = None) -> None:
        self.path = Path(path).absolute()
        self._layer_path = Path(layer).absolute() if layer is not None else self.path.parent / DEFAULT_LAYER
        stage = open_stage(self.path)
        placement = find_placement(stage, str(self.path))
        self._check_layer_path(stage, placement)
        self._layer = self._open_edit_layer(stage)
        self._parent = placement.parent
        self._entry_added: str | None = None
        if placement.parent is None:  # a groom opened directly: the edit layer sublayers it
            groom_file = placement.groom.realPath
            if os.path.normpath(groom_file) not in {
                os.path.normpath(Sdf.ComputeAssetPathRelativeToLayer(self._layer, e))
                for e in self._layer.subLayerPaths
            }:
                self._layer.subLayerPaths.append(sublayer_path(groom_file, self._layer_path))
            stage = Usd.Stage.Open(self._layer)
        else:
            before = list(placement.parent.subLayerPaths)
            if insert_above(placement.parent, placement.groom, self._layer_path):
                self._entry_added = next(e for e in placement.parent.subLayerPaths if e not in before)
        self.stage = stage
        self.groom = placement.groom
        self.time = Usd.TimeCode(stage.GetStartTimeCode()) if stage.HasAuthoredTimeCodeRange() else REST
        self._saved = self._layer.ExportToString()  # the layer as on disk (or empty, when new)
        # What is known of the layer's content, dropped when a change notice comes: its
        # text (exported only when asked), a snapshot (see Step) and a state number
        # (a new one per change, an undo's or redo's back to the step's).
        self._text: str | None = self._saved
        self._snap: Sdf.Layer | None = None
        self._state = self._saved_state = 0
        self._states = 0
        self._listener = Tf.Notice.Register(
            Sdf.Notice.LayersDidChangeSentPerLayer, self._layer_changed, self._layer
        )
        self._undo: list[Step] = []
        self._redo: list[Step] = []
        self._group: tuple[str, Sdf.Layer, int] | None = None
        self._group_depth = 0
        self.selection: list[NodeRef] = []
        self.read_skeletons()  # bad skeletons fail here, before any edit

    # ---- opening ----------------------------------------------------------------

    def _check_layer_path(self, stage: Usd.Stage, placement) -> None:
        target = os.path.normpath(str(self._layer_path))
        if self._layer_path.suffix not in (".usda", ".usdc", ".usd"):
            raise CelHairError(
                "is not a .usda/.usdc path", file=self._layer_path, fix="pass --layer edits.usda"
            )
        parent_entries = set()
        if placement.parent is not None:
            parent_entries = {
                os.path.normpath(Sdf.ComputeAssetPathRelativeToLayer(placement.parent, e))
                for e in placement.parent.subLayerPaths
            }
        for used in stage.GetUsedLayers():
            if used.anonymous or os.path.normpath(used.realPath) != target:
                continue
            if target not in parent_entries or used == placement.groom:
                raise CelHairError(
                    "is a layer of the shot itself, not an edit layer",
                    file=self._layer_path,
                    fix="pass --layer a new file such as edits.usda",
                )
        if self._layer_path.exists():
            if self._layer_path.is_dir() or _read_only(self._layer_path):
                raise CelHairError(
                    "the edit layer is read-only",
                    file=self._layer_path,
                    fix="make it writable (chmod u+w) or pass --layer another file",
                )
        elif not self._layer_path.parent.is_dir() or _read_only(self._layer_path.parent):
            raise CelHairError(
                "the edit layer's folder does not exist or is not writable",
                file=self._layer_path,
                fix="pass --layer a path in a writable folder",
            )

    def _open_edit_layer(self, stage: Usd.Stage) -> Sdf.Layer:
        if not self._layer_path.exists():
            return new_layer_like(
                stage,
                self._layer_path,
                "Skeleton edits authored by celhair edit, sublayered above the groom.",
            )
        try:
            layer = Sdf.Layer.FindOrOpen(str(self._layer_path))
        except Exception as exc:  # Tf.ErrorException
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise CelHairError(
                f"the edit layer is not a USD layer usd-core can read ({first})",
                file=self._layer_path,
                fix="pass --layer another file, or remove this one",
            ) from None
        if layer is None:
            raise CelHairError(
                "the edit layer is not a USD layer usd-core can read",
                file=self._layer_path,
                fix="pass --layer another file",
            )
        return layer

    @property
    def edit_layer(self) -> Path:
        """The edit layer's path."""
        return self._layer_path

    def sublayering_path(self) -> Path:
        """The file of the layer that sublayers the edit layer (the shot to re-simulate)."""
        return Path(self._parent.realPath) if self._parent is not None else self._layer_path

    @property
    def layer(self) -> Sdf.Layer:
        """The edit layer itself (the only layer edits are authored into)."""
        return self._layer

    @property
    def dirty(self) -> bool:
        """Whether there are edits not yet saved: the layer's text against the saved one
        (exported when it changed since it was last asked)."""
        return self._layer_text() != self._saved

    @property
    def edited(self) -> bool:
        """Whether the layer may differ from the saved one, without exporting it (the
        window's status after every change): a change since the save that no undo or
        redo took back. Edits that cancel out by hand still count."""
        return self._state != self._saved_state

    def _layer_changed(self, _notice, _sender) -> None:
        self._text = self._snap = None
        self._states += 1
        self._state = self._states

    def _import(self, text: str) -> None:
        """Put the edit layer back to ``text`` (an export of it), which is then its text."""
        self._layer.ImportFromString(text)
        self._text = text

    def _snapshot(self) -> Sdf.Layer:
        """A snapshot of the edit layer's content (kept while it is unchanged)."""
        if self._snap is None:
            snap = Sdf.Layer.CreateAnonymous(".usda")
            snap.TransferContent(self._layer)
            self._snap = snap
        return self._snap

    def _restore(self, snap: Sdf.Layer, state: int) -> None:
        """Put the edit layer's content back to a snapshot of it, taken at ``state``."""
        self._layer.TransferContent(snap)
        self._snap, self._state = snap, state

    def _layer_text(self) -> str:
        """The edit layer as text, exported only when it changed since the last time."""
        if self._text is None:
            self._text = self._layer.ExportToString()
        return self._text

    # ---- reading ----------------------------------------------------------------

    def skeleton_paths(self) -> list[str]:
        return [str(p.GetPath()) for p in skeleton_prims(self.stage)]

    def skeletons(self, prim_path: str) -> Skeletons:
        """One skeleton prim at the rest pose (points at the default time code)."""
        prim = self.stage.GetPrimAtPath(prim_path)
        if not prim:
            raise CelHairError(
                "no such prim", file=str(self.path), prim=prim_path, fix="select an existing prim"
            )
        return read_prim(prim, REST, file=str(self.path), xform_cache=UsdGeom.XformCache(self.time))

    def read_skeletons(self) -> list[Skeletons]:
        """Every skeleton prim at the rest pose."""
        cache = UsdGeom.XformCache(self.time)
        return [
            read_prim(p, REST, file=str(self.path), xform_cache=cache) for p in skeleton_prims(self.stage)
        ]

    def node_position(self, ref: NodeRef) -> np.ndarray:
        """A node's world position at the rest pose."""
        sk = self.skeletons(ref[0])
        return sk.world_points()[sk.curve(ref[1]).start + ref[2]]

    def head_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """The head's world origin and its rows E_x, E_y, E_z (unit); the world when no
        ancestor Xform of the hair is named Head."""
        cache = UsdGeom.XformCache(self.time)
        for path in self.skeleton_paths():
            prim = self.stage.GetPrimAtPath(path).GetParent()
            while prim and not prim.IsPseudoRoot():
                if prim.GetName().lower() == "head" and prim.IsA(UsdGeom.Xformable):
                    m = np.array(cache.GetLocalToWorldTransform(prim), dtype=np.float64)
                    return m[3, :3].copy(), m[:3, :3] / np.linalg.norm(m[:3, :3], axis=1, keepdims=True)
                prim = prim.GetParent()
        return np.zeros(3), np.eye(3)

    def simulation_layers(self) -> list[Sdf.Layer]:
        """Layers of the stack holding time-sampled points of a skeleton prim (sim layers)."""
        names = [Sdf.Path(p).AppendProperty("points") for p in self.skeleton_paths()]
        return [
            layer
            for layer in self.stage.GetLayerStack(includeSessionLayers=False)
            if layer not in (self._layer, self.groom)
            and any(layer.GetNumTimeSamplesForPath(n) for n in names)
        ]

    def simulated_frames(self) -> tuple[int, int] | None:
        """The first and last frame the simulation layers sample, or None without any."""
        times = [
            t
            for layer in self.simulation_layers()
            for p in self.skeleton_paths()
            for t in layer.ListTimeSamplesForPath(Sdf.Path(p).AppendProperty("points"))
        ]
        return (int(min(times)), int(max(times))) if times else None

    def show_rest_pose(self) -> list[str]:
        """Mute the simulation layers on this stage (never on disk), so every frame shows
        the rest pose that edits apply to; returns their paths. A sim layer is stale
        once the rest pose is edited: re-run ``celhair sim``."""
        muted = [layer.realPath or layer.identifier for layer in self.simulation_layers()]
        for layer in self.simulation_layers():
            self.stage.MuteLayer(layer.identifier)
        return muted

    # ---- selection --------------------------------------------------------------

    def select(
        self, prim_path: str, curve: int | None = None, node: int | None = None, add: bool = False
    ) -> None:
        """Select one node, a whole curve (``node=None``) or a whole prim (``curve=None``);
        replaces the selection unless ``add``."""
        self.select_many(self._expand(prim_path, curve, node), add=add)

    def select_many(self, refs: Iterable[NodeRef], add: bool = False) -> None:
        refs = [(str(p), int(c), int(n)) for p, c, n in refs]
        chosen = list(self.selection) if add else []
        known = set(chosen)
        chosen += [r for r in refs if r not in known and not known.add(r)]
        self.selection = chosen

    def clear_selection(self) -> None:
        self.selection = []

    def _expand(self, prim_path: str, curve: int | None, node: int | None) -> list[NodeRef]:
        sk = self.skeletons(prim_path)
        curves = range(sk.curve_count) if curve is None else [curve]
        refs = []
        for c in curves:
            if not 0 <= c < sk.curve_count:
                raise CelHairError(
                    f"curve {c} does not exist ({sk.curve_count} curves)", prim=prim_path, fix="pick a curve"
                )
            count = int(sk.counts[c])
            if node is not None and not 0 <= node < count:
                raise CelHairError(f"curve {c} has no node {node} ({count} nodes)", prim=prim_path)
            refs += [(prim_path, c, n) for n in (range(count) if node is None else [node])]
        return refs

    def _selected_by_prim(self) -> dict[str, list[tuple[int, int]]]:
        grouped: dict[str, list[tuple[int, int]]] = {}
        for prim, curve, node in self.selection:
            grouped.setdefault(prim, []).append((curve, node))
        return grouped

    def _selected_indices(self, sk: Skeletons, picks: list[tuple[int, int]]) -> np.ndarray:
        offsets = sk.offsets
        return np.array([offsets[c] + n for c, n in picks], dtype=np.int64)

    def _require_selection(self, what: str) -> None:
        if not self.selection:
            raise CelHairError(
                f"nothing is selected to {what}", fix="select nodes first (click, box or select())"
            )

    def _prune_selection(self) -> None:
        """Drop selected nodes that an undo, redo or delete removed."""
        kept = []
        counts = {}
        for ref in self.selection:
            if ref[0] not in counts:
                prim = self.stage.GetPrimAtPath(ref[0])
                counts[ref[0]] = (
                    list(UsdGeom.BasisCurves(prim).GetCurveVertexCountsAttr().Get(REST) or [])
                    if prim and prim.IsActive()
                    else []
                )
            c = counts[ref[0]]
            if ref[1] < len(c) and ref[2] < c[ref[1]]:
                kept.append(ref)
        self.selection = kept

    # ---- history ----------------------------------------------------------------

    def begin_step(self, label: str) -> None:
        """Open an undoable step; edits until the matching :meth:`end_step` form one
        step (a mouse drag is one step). Steps nest; the outermost one counts."""
        if self._group_depth == 0:
            self._group = (label, self._snapshot(), self._state)
        self._group_depth += 1

    def end_step(self, *, rollback: bool = False) -> None:
        """Close a step; with ``rollback`` the outermost step's edits are undone unrecorded."""
        self._group_depth -= 1
        if self._group_depth:
            return
        label, before, before_state = self._group
        self._group = None
        if rollback:
            self._restore(before, before_state)
            return
        if self._snap is not before:  # the layer changed inside the step
            self._undo.append(Step(label, before, self._snapshot(), before_state, self._state))
            self._redo.clear()

    @contextlib.contextmanager
    def step(self, label: str) -> Iterator[None]:
        """One undoable step around the edits inside; a step that raises is rolled back."""
        self.begin_step(label)
        try:
            yield
        except BaseException:
            self.end_step(rollback=True)
            raise
        self.end_step()

    def undo(self) -> str | None:
        """Undo the last step; returns its label (None when there is nothing to undo)."""
        if not self._undo:
            return None
        last = self._undo.pop()
        self._restore(last.before, last.before_state)
        self._redo.append(last)
        self._prune_selection()
        return last.label

    def redo(self) -> str | None:
        if not self._redo:
            return None
        last = self._redo.pop()
        self._restore(last.after, last.after_state)
        self._undo.append(last)
        self._prune_selection()
        return last.label

    @property
    def undo_labels(self) -> list[str]:
        return [s.label for s in self._undo]

    # ---- authoring --------------------------------------------------------------

    def _author(self, sk: Skeletons, fields: Sequence[str]) -> None:
        """Author the named arrays of ``sk`` into the edit layer (whole arrays).

        ``fields`` from: points, counts, radius, weight; ``extent`` follows points and
        radius, ``widths`` follows radius."""
        check_skeletons(sk, str(self._layer_path))
        prim = self.stage.GetPrimAtPath(sk.path)
        curves = UsdGeom.BasisCurves(prim)
        with Usd.EditContext(self.stage, Usd.EditTarget(self._layer)), Sdf.ChangeBlock():
            if "counts" in fields:
                curves.GetCurveVertexCountsAttr().Set(Vt.IntArray.FromNumpy(sk.counts.astype(np.int32)))
            if "points" in fields:
                curves.GetPointsAttr().Set(vec3f_array(sk.points))
            if "radius" in fields:
                prim.GetAttribute(RADIUS).Set(float_array(sk.radius))
                curves.GetWidthsAttr().Set(float_array(2.0 * sk.radius))
            if "weight" in fields:
                prim.GetAttribute(WEIGHT).Set(float_array(sk.weight))
            if {"points", "radius", "counts"} & set(fields):
                curves.GetExtentAttr().Set(vec3f_array(points_extent(sk.points, sk.radius)))

    def _to_local(self, sk: Skeletons, world: np.ndarray) -> np.ndarray:
        m = sk.local_to_world
        return (np.asarray(world, dtype=np.float64).reshape(-1, 3) - m[3, :3]) @ np.linalg.inv(m[:3, :3])

    def move(self, delta: Sequence[float]) -> None:
        """Offset the selected nodes by ``delta`` in world space (authored as local points)."""
        delta = np.asarray(delta, dtype=np.float64).reshape(3)
        if not np.isfinite(delta).all():
            raise CelHairError(f"move by {delta.tolist()} is not finite", fix="pass a finite offset")
        self._require_selection("move")
        with self.step("move"):
            for path, picks in self._selected_by_prim().items():
                sk = self.skeletons(path)
                local = delta @ np.linalg.inv(sk.local_to_world[:3, :3])
                sk.points[self._selected_indices(sk, picks)] += local
                self._author(sk, ("points",))

    def move_to(self, ref: NodeRef, world: Sequence[float]) -> None:
        """Put one node at a world position (the window's drags end here)."""
        sk = self.skeletons(ref[0])
        index = sk.offsets[ref[1]] + ref[2]
        with self.step("move"):
            sk.points[index] = self._to_local(sk, world)[0]
            self._author(sk, ("points",))

    def _set_per_node(self, field: str, value: float | None, factor: float | None, label: str) -> None:
        self._require_selection(label)
        with self.step(label):
            for path, picks in self._selected_by_prim().items():
                sk = self.skeletons(path)
                index = self._selected_indices(sk, picks)
                values = getattr(sk, field)
                values[index] = value if factor is None else values[index] * factor
                self._author(sk, (field,))

    def set_radius(self, value: float) -> None:
        """Set the blobby radius (stage units) of the selected nodes."""
        if not (math.isfinite(value) and value > 0):
            raise CelHairError(
                f"radius {value} is not a positive number", fix="pass a radius greater than zero"
            )
        self._set_per_node("radius", float(value), None, "radius")

    def scale_radius(self, factor: float) -> None:
        """Multiply the selected nodes' radius by ``factor`` (the mouse wheel)."""
        if not (math.isfinite(factor) and factor > 0):
            raise CelHairError(f"radius factor {factor} is not a positive number", fix="pass a factor > 0")
        self._set_per_node("radius", None, float(factor), "radius")

    def set_weight(self, value: float) -> None:
        """Set the blobby weight of the selected nodes."""
        if not math.isfinite(value):
            raise CelHairError(f"weight {value} is not finite", fix="pass a finite weight")
        self._set_per_node("weight", float(value), None, "weight")

    def scale_weight(self, factor: float) -> None:
        """Multiply the selected nodes' weight by ``factor`` (a Ctrl + drag)."""
        if not (math.isfinite(factor) and factor > 0):
            raise CelHairError(f"weight factor {factor} is not a positive number", fix="pass a factor > 0")
        self._set_per_node("weight", None, float(factor), "weight")

    def set_threshold(self, value: float, prim_paths: Iterable[str] | None = None) -> None:
        """Set the groom's threshold on the given prims (default: every skeleton prim)."""
        if not (math.isfinite(value) and value > 0):
            raise CelHairError(f"threshold {value} is not a positive number", fix="pass a threshold > 0")
        paths = list(prim_paths) if prim_paths is not None else self.skeleton_paths()
        with self.step("threshold"), Usd.EditContext(self.stage, Usd.EditTarget(self._layer)):
            for path in paths:
                self.stage.GetPrimAtPath(path).GetAttribute(THRESHOLD).Set(float(value))

    # ---- topology ---------------------------------------------------------------

    def _rebuild(self, sk: Skeletons, curves: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> None:
        """Replace a prim's curves by (points, radius, weight) triples; a prim left with no
        curve is deactivated."""
        if not curves:
            with Usd.EditContext(self.stage, Usd.EditTarget(self._layer)):
                self.stage.GetPrimAtPath(sk.path).SetActive(False)
            return
        sk.points = np.concatenate([c[0] for c in curves]).reshape(-1, 3)
        sk.radius = np.concatenate([c[1] for c in curves])
        sk.weight = np.concatenate([c[2] for c in curves])
        sk.counts = np.array([len(c[0]) for c in curves], dtype=np.int64)
        self._author(sk, ("counts", "points", "radius", "weight"))

    @staticmethod
    def _curves_of(sk: Skeletons) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        return [
            (sk.points[sk.curve(c)].copy(), sk.radius[sk.curve(c)].copy(), sk.weight[sk.curve(c)].copy())
            for c in range(sk.curve_count)
        ]

    def insert_node(
        self, ref: NodeRef | None = None, point: Sequence[float] | None = None, radius: float | None = None
    ) -> NodeRef:
        """Insert a node after ``ref`` (default: the one selected node). Between two nodes
        it goes at their midpoint; after a tip it extends the skeleton by its last
        segment (or to ``point``, world space). Radius and weight are interpolated or
        carried on. Selects and returns the new node."""
        if ref is None:
            if len(self.selection) != 1:
                raise CelHairError(
                    f"insert_node needs one selected node ({len(self.selection)} selected)",
                    fix="select the node to insert after",
                )
            ref = self.selection[0]
        path, curve, node = ref
        sk = self.skeletons(path)
        curves = self._curves_of(sk)
        pts, rad, wgt = curves[curve]
        if point is not None:
            new_point = self._to_local(sk, point)[0]
        elif node + 1 < len(pts):
            new_point = 0.5 * (pts[node] + pts[node + 1])
        else:
            new_point = pts[node] + (
                pts[node] - pts[node - 1] if len(pts) > 1 else np.array([0, 0, -rad[node]])
            )
        nxt = min(node + 1, len(pts) - 1)
        new_radius = float(radius) if radius is not None else 0.5 * (rad[node] + rad[nxt])
        new_weight = 0.5 * (wgt[node] + wgt[nxt])
        at = node + 1
        curves[curve] = (
            np.insert(pts, at, new_point, axis=0),
            np.insert(rad, at, new_radius),
            np.insert(wgt, at, new_weight),
        )
        with self.step("insert node"):
            self._rebuild(sk, curves)
        new_ref = (path, curve, at)
        self.selection = [new_ref]
        return new_ref

    def delete_selected(self) -> None:
        """Delete the selected nodes; a curve left with fewer than two nodes goes, and a
        prim left with no curve is deactivated."""
        self._require_selection("delete")
        with self.step("delete"):
            for path, picks in self._selected_by_prim().items():
                sk = self.skeletons(path)
                doomed = set(picks)
                curves = []
                for c, (pts, rad, wgt) in enumerate(self._curves_of(sk)):
                    keep = np.array([(c, n) not in doomed for n in range(len(pts))], dtype=bool)
                    if keep.sum() >= 2:
                        curves.append((pts[keep], rad[keep], wgt[keep]))
                self._rebuild(sk, curves)
        self.selection = []

    def _target_prim(self, prim_path: str | None) -> str:
        if prim_path is not None:
            return prim_path
        if self.selection:
            return self.selection[0][0]
        paths = self.skeleton_paths()
        if not paths:
            raise CelHairError("the stage has no skeleton prim to add to", file=str(self.path))
        return paths[0]

    def _append_curves(
        self, path: str, new: list[tuple[np.ndarray, np.ndarray, np.ndarray]], label: str
    ) -> None:
        sk = self.skeletons(path)
        curves = self._curves_of(sk)
        first = len(curves)
        with self.step(label):
            self._rebuild(sk, curves + new)
        self.selection = [(path, first + k, n) for k, c in enumerate(new) for n in range(len(c[0]))]

    def new_skeleton(
        self,
        points: Sequence[Sequence[float]],
        radius: float | Sequence[float],
        weight: float | Sequence[float] = 1.0,
        prim_path: str | None = None,
    ) -> NodeRef:
        """Add a skeleton through world-space ``points`` (at least two) to a prim (default:
        the selected prim, else the first), so it blends with that prim's field.
        Selects it; returns the ref of its first node."""
        path = self._target_prim(prim_path)
        sk = self.skeletons(path)
        world = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if world.shape[0] < 2:
            raise CelHairError(
                f"a skeleton needs at least two nodes ({world.shape[0]} given)", fix="give two or more points"
            )
        n = world.shape[0]
        scale = uniform_scale(sk.local_to_world)
        rad = np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,)) / scale
        wgt = np.broadcast_to(np.asarray(weight, dtype=np.float64), (n,)).copy()
        self._append_curves(path, [(self._to_local(sk, world), rad.copy(), wgt)], "new skeleton")
        return self.selection[0]

    def _selected_curves(self) -> dict[str, list[int]]:
        return {path: sorted({c for c, _ in picks}) for path, picks in self._selected_by_prim().items()}

    def _copy_selected_curves(self, label: str, world_map) -> None:
        """Append a copy of each curve holding selected nodes, its world points passed
        through ``world_map`` ((N, 3) -> (N, 3)); selects the copies."""
        self._require_selection(label)
        with self.step(label):
            added = []
            for path, curve_ids in self._selected_curves().items():
                sk = self.skeletons(path)
                world = world_map(sk.world_points())
                copies = [
                    (
                        self._to_local(sk, world[sk.curve(c)]),
                        sk.radius[sk.curve(c)].copy(),
                        sk.weight[sk.curve(c)].copy(),
                    )
                    for c in curve_ids
                ]
                self._append_curves(path, copies, label)
                added += self.selection
        self.selection = added

    def duplicate_selected(self, offset: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """Copy the curves holding selected nodes, offset in world space; selects the copies."""
        offset = np.asarray(offset, dtype=np.float64).reshape(3)
        self._copy_selected_curves("duplicate", lambda world: world + offset)

    def mirror_selected(self) -> None:
        """Mirror the curves holding selected nodes across the head's sagittal plane (through
        the head's origin, normal to its E_x) as new curves; selects the mirrored copies."""
        origin, frame = self.head_frame()
        normal = frame[0]
        self._copy_selected_curves(
            "mirror", lambda world: world - 2.0 * ((world - origin) @ normal)[:, None] * normal
        )

    # ---- material ---------------------------------------------------------------

    def hair_toon_shader(self) -> UsdShade.Shader:
        for path in self.skeleton_paths():
            material, _ = UsdShade.MaterialBindingAPI(self.stage.GetPrimAtPath(path)).ComputeBoundMaterial()
            shader = toon_shader(material) if material else None
            if shader:
                return shader
        raise CelHairError(
            "no CelHairToon material is bound to the hair",
            file=str(self.path),
            fix="bind a material with a CelHairToon shader (see schemas/shaderDefs.usda)",
        )

    def material_inputs(self) -> dict[str, object]:
        """The toon material's editable inputs as the renderer reads them."""
        from celhair.render.toon import read_toon_material

        shader = self.hair_toon_shader()
        material = read_toon_material(UsdShade.Material(shader.GetPrim().GetParent()), str(self.path))
        return {name: getattr(material, name) for name in MATERIAL_INPUTS}

    def set_material_input(self, name: str, value) -> None:
        """Author one toon material input (t_specular, t_diffuse, c_specular, c_diffuse,
        c_shade, outline) into the edit layer."""
        if name not in MATERIAL_INPUTS:
            raise CelHairError(
                f"unknown material input {name!r}", fix=f"choose one of {', '.join(MATERIAL_INPUTS)}"
            )
        shader = self.hair_toon_shader()
        if name == "outline":
            type_name, value = Sdf.ValueTypeNames.Bool, bool(value)
        elif name in COLOUR_INPUTS:
            rgb = [float(v) for v in value]
            if len(rgb) != 3 or not all(math.isfinite(v) and v >= 0 for v in rgb):
                raise CelHairError(f"{name} = {value!r} is not a colour", fix="pass three finite values >= 0")
            type_name, value = Sdf.ValueTypeNames.Color3f, Gf.Vec3f(*rgb)
        else:
            if not math.isfinite(float(value)):
                raise CelHairError(f"{name} = {value!r} is not finite", fix="pass a finite value")
            type_name, value = Sdf.ValueTypeNames.Float, float(value)
        with self.step(name), Usd.EditContext(self.stage, Usd.EditTarget(self._layer)):
            shader_input = shader.GetInput(name) or shader.CreateInput(name, type_name)
            shader_input.Set(value)

    # ---- saving -----------------------------------------------------------------

    def save(self) -> None:
        """Write the edit layer atomically, then (the first time) add its sublayer entry to
        the layer that sublayers the groom, also atomically."""
        if self._layer_path.exists() and _read_only(self._layer_path):
            raise CelHairError(
                "the edit layer is read-only", file=self._layer_path, fix="make it writable or save elsewhere"
            )
        export_layer(self._layer, self._layer_path)
        self._saved = self._layer_text()
        self._saved_state = self._state
        if self._entry_added is not None:
            parent = self._parent
            on_disk = Sdf.Layer.OpenAsAnonymous(parent.realPath)
            index = list(parent.subLayerPaths).index(self._entry_added)
            on_disk.subLayerPaths.insert(index, self._entry_added)
            export_layer(on_disk, parent.realPath)
            self._entry_added = None

    def close(self) -> None:
        """Forget unsaved edits in memory: the layers of the shot are as on disk again."""
        if self._entry_added is not None and self._parent is not None:
            entries = list(self._parent.subLayerPaths)
            if self._entry_added in entries:
                self._parent.subLayerPaths.remove(self._entry_added)
            self._entry_added = None
        if self.dirty:
            self._import(self._saved)

    def __enter__(self) -> Session:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
