"""The headless editing model on real example stages: where the edit layer goes,
what each edit authors, undo byte for byte, saving, and bad input."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd

from celhair.editor import Session
from celhair.errors import CelHairError
from celhair.fileio import open_stage
from celhair.schemas.skeleton import read_prim
from tests.conftest import assert_stage_valid
from tests.editor.stages import write_sim_layers

TAIL = "/Character/Head/Hair/SideTail"


def _bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


@pytest.fixture
def shot(example_copy):
    folder = example_copy("side-tail")
    return folder / "shot.usda"


@pytest.fixture
def sim_shot(shot):
    return write_sim_layers(shot)


def _rest(path: Path, prim: str = TAIL):
    stage = open_stage(path)
    return read_prim(stage.GetPrimAtPath(prim), Usd.TimeCode.Default())


def test_edit_layer_sits_directly_above_the_groom_below_the_sim(sim_shot):
    folder = sim_shot.parent
    before = _bytes(folder)
    with Session(sim_shot) as session:
        assert session.edit_layer == folder / "edits.usda"
        stack = [Path(layer.realPath).name for layer in session.stage.GetLayerStack(False)]
        assert stack == ["sim.shot.usda", "sim.usdc", "shot.usda", "edits.usda", "groom.usda"]
        session.select(TAIL, 0, 3)
        session.move((0.0, 0.0, 0.01))
        # the sim's time samples still win at a frame; the rest pose shows the edit
        attr = session.stage.GetPrimAtPath(TAIL).GetAttribute("points")
        assert attr.GetResolveInfo(2.0).GetSource() == Usd.ResolveInfoSourceTimeSamples
        defaults = [spec.layer for spec in attr.GetPropertyStack() if spec.HasDefaultValue()]
        assert defaults[0] == session.layer
        session.save()
    after = _bytes(folder)
    for name in ("groom.usda", "sim.usdc", "sim.shot.usda"):
        assert after[name] == before[name], f"{name} changed"
    shot_text = after["shot.usda"].decode()
    assert "@./edits.usda@,\n        @./groom.usda@" in shot_text  # one entry, right above the groom
    assert shot_text.replace("        @./edits.usda@,\n", "") == before["shot.usda"].decode()
    assert_stage_valid(folder / "edits.usda")


def test_move_authors_world_offset_as_local_points_in_the_edit_layer(shot):
    groom_before = (shot.parent / "groom.usda").read_bytes()
    original = _rest(shot)
    with Session(shot) as session:
        session.select(TAIL, 2, 4)
        session.select(TAIL, 2, 5, add=True)
        delta = np.array([0.003, -0.002, 0.01])
        session.move(delta)
        session.save()
        edits = session.layer
        spec = edits.GetPrimAtPath(TAIL)
        assert spec.specifier == Sdf.SpecifierOver
        assert set(spec.attributes.keys()) == {"points", "extent"}
    edited = _rest(shot)
    moved = original.offsets[2] + np.array([4, 5])
    expected = original.world_points().copy()
    expected[moved] += delta
    np.testing.assert_allclose(edited.world_points(), expected, atol=2e-6)
    others = np.setdiff1d(np.arange(original.node_count), moved)
    assert np.array_equal(edited.points[others], original.points[others])
    assert (shot.parent / "groom.usda").read_bytes() == groom_before


def test_undo_restores_the_edit_layer_byte_identical_and_redo_reapplies(shot):
    with Session(shot) as session:
        empty = session.layer.ExportToString()
        session.select(TAIL, 0, 1)
        session.move((0.0, 0.01, 0.0))
        session.save()
        saved = session.edit_layer.read_bytes()
        after_move = session.layer.ExportToString()
        session.set_radius(0.02)
        session.set_weight(0.7)
        session.insert_node()
        session.delete_selected()
        assert session.undo_labels == ["move", "radius", "weight", "insert node", "delete"]
        for _ in range(4):
            session.undo()
        assert session.layer.ExportToString() == after_move
        session.save()
        assert session.edit_layer.read_bytes() == saved
        session.undo()
        assert session.layer.ExportToString() == empty
        assert session.redo() == "move"
        assert session.layer.ExportToString() == after_move
        assert session.undo() == "move" and session.undo() is None


def test_undo_steps_export_nothing_and_see_changes_made_beside_the_session(shot, monkeypatch):
    exports = []
    export = Sdf.Layer.ExportToString
    monkeypatch.setattr(Sdf.Layer, "ExportToString", lambda layer: exports.append(1) or export(layer))
    with Session(shot) as session:
        session.select(TAIL, 0, 1)
        exports.clear()
        texts = []
        for i in range(3):  # each step snapshots the layer; its text is never needed
            session.move((0.0, 0.001 * (i + 1), 0.0))
            texts.append(export(session.layer))
        assert len(exports) == 0 and session.edited
        assert session.dirty and session.dirty and len(exports) == 1  # exported once, when asked
        # a change made beside the Session's own edits is seen: undo goes back to it exactly
        with Usd.EditContext(session.stage, Usd.EditTarget(session.layer)):
            session.stage.GetPrimAtPath(TAIL).SetCustomDataByKey("note", "beside")
        outside = export(session.layer)
        session.set_radius(0.02)
        session.undo()
        assert export(session.layer) == outside
        session.undo()
        assert export(session.layer) == texts[1]
        session.undo()
        assert export(session.layer) == texts[0]
        assert session.redo() == "move" and export(session.layer) == texts[1]
        # a drag: one step around many moves, edited all along, nothing exported
        exports.clear()
        session.begin_step("move")
        for _ in range(4):
            session.move((0.001, 0.0, 0.0))
            assert session.edited
        session.end_step()
        assert len(exports) == 0 and session.undo_labels[-1] == "move"
        session.save()
        assert not session.edited and not session.dirty
        session.undo()
        assert session.edited and session.dirty
        session.redo()  # back to the saved content
        assert not session.edited and not session.dirty


def test_radius_weight_and_threshold_author_whole_arrays(shot):
    with Session(shot) as session:
        session.select(TAIL, 1, None)  # a whole curve
        session.set_radius(0.015)
        session.scale_radius(2.0)
        session.set_weight(0.5)
        session.set_threshold(0.4)
        session.save()
    edited = _rest(shot)
    sl = edited.curve(1)
    np.testing.assert_allclose(edited.radius[sl], 0.03, rtol=1e-6)
    np.testing.assert_allclose(edited.weight[sl], 0.5)
    assert edited.threshold == pytest.approx(0.4)
    spec = Sdf.Layer.FindOrOpen(str(shot.parent / "edits.usda")).GetPrimAtPath(TAIL)
    assert spec.attributes["widths"].default[sl.start] == pytest.approx(0.06)
    assert len(spec.attributes["primvars:celhair:radius"].default) == edited.node_count


def test_insert_extend_delete_keep_curves_valid(shot):
    original = _rest(shot)
    with Session(shot) as session:
        tip = int(original.counts[0]) - 1
        new = session.insert_node((TAIL, 0, tip))  # extends past the tip
        assert new == (TAIL, 0, tip + 1)
        mid = session.insert_node((TAIL, 0, 0))  # midpoint of nodes 0 and 1
        sk = session.skeletons(TAIL)
        np.testing.assert_allclose(sk.points[1], 0.5 * (original.points[0] + original.points[1]), atol=1e-6)
        assert mid == (TAIL, 0, 1)
        assert sk.counts[0] == original.counts[0] + 2
        # deleting all but one node of curve 3 removes the curve
        session.select_many([(TAIL, 3, n) for n in range(1, int(original.counts[3]))])
        session.delete_selected()
        sk = session.skeletons(TAIL)
        assert sk.curve_count == original.curve_count - 1
        session.save()
    assert_stage_valid(shot)


def test_new_skeleton_duplicate_and_mirror(shot):
    original = _rest(shot)
    with Session(shot) as session:
        origin, frame = session.head_frame()
        points = origin + np.array([[0.05, -0.1, 0.1], [0.06, -0.12, 0.05], [0.07, -0.13, 0.0]])
        first = session.new_skeleton(points, radius=0.01)
        sk = session.skeletons(TAIL)
        assert first == (TAIL, original.curve_count, 0)
        np.testing.assert_allclose(sk.world_points()[sk.curve(original.curve_count)], points, atol=1e-6)
        session.mirror_selected()
        sk = session.skeletons(TAIL)
        mirrored = sk.world_points()[sk.curve(original.curve_count + 1)]
        expected = points - 2 * ((points - origin) @ frame[0])[:, None] * frame[0]
        np.testing.assert_allclose(mirrored, expected, atol=1e-6)
        session.duplicate_selected(offset=(0, 0, 0.01))
        sk = session.skeletons(TAIL)
        assert sk.curve_count == original.curve_count + 3
        np.testing.assert_allclose(
            sk.world_points()[sk.curve(original.curve_count + 2)], expected + [0, 0, 0.01], atol=1e-6
        )
        session.save()
    assert_stage_valid(shot)


def test_material_inputs_are_edited_in_the_edit_layer(shot):
    groom_before = (shot.parent / "groom.usda").read_bytes()
    with Session(shot) as session:
        session.set_material_input("t_diffuse", 0.45)
        session.set_material_input("c_shade", (0.2, 0.1, 0.05))
        session.set_material_input("outline", False)
        values = session.material_inputs()
        assert values["t_diffuse"] == pytest.approx(0.45)
        assert values["c_shade"] == pytest.approx((0.2, 0.1, 0.05))
        assert values["outline"] is False
        session.undo()
        assert session.material_inputs()["outline"] is True
    assert (shot.parent / "groom.usda").read_bytes() == groom_before


def test_unsaved_session_leaves_every_layer_as_it_was(shot):
    folder = shot.parent
    before = _bytes(folder)
    session = Session(shot)
    session.select(TAIL, 0, 0)
    session.move((0.01, 0, 0))
    assert session.dirty
    session.close()
    assert _bytes(folder) == before
    # the in-memory shot layer has no edit entry left either
    assert "./edits.usda" not in Sdf.Layer.Find(str(shot)).subLayerPaths


def test_reopening_shows_the_edits_and_removing_the_entry_gives_the_groom_back(shot):
    original = _rest(shot)
    with Session(shot) as session:
        session.select(TAIL, 0, 2)
        session.move((0.0, 0.0, 0.02))
        session.save()
    with Session(shot) as again:  # the saved layer is found and kept in place
        sk = again.skeletons(TAIL)
        assert sk.world_points()[2][2] == pytest.approx(original.world_points()[2][2] + 0.02, abs=1e-6)
        assert not again.dirty
    assert shot.read_text().count("edits.usda") == 1
    root = Sdf.Layer.OpenAsAnonymous(str(shot))
    root.subLayerPaths.remove("./edits.usda")
    root.Export(str(shot))
    Sdf.Layer.Find(str(shot)).Reload(force=True)
    assert np.array_equal(_rest(shot).points, original.points)


def test_a_groom_opened_directly_gets_an_edit_layer_that_sublayers_it(shot):
    groom = shot.parent / "groom.usda"
    before = groom.read_bytes()
    with Session(groom, layer=shot.parent / "groom-edits.usda") as session:
        session.select(TAIL, 0, 0)
        session.set_radius(0.03)
        session.save()
    assert groom.read_bytes() == before
    assert _rest(shot.parent / "groom-edits.usda").radius[0] == pytest.approx(0.03)


def test_bad_input_is_one_clear_error_and_nothing_changes(shot, tmp_path):
    folder = shot.parent
    before = _bytes(folder)
    not_usd = tmp_path / "notes.usda"
    not_usd.write_text("this is not USD\n")
    with pytest.raises(CelHairError, match="not a USD file"):
        Session(not_usd)
    read_only = folder / "locked.usda"
    Sdf.Layer.CreateAnonymous().Export(str(read_only))
    os.chmod(read_only, 0o444)
    with pytest.raises(CelHairError, match="read-only"):
        Session(shot, layer=read_only)
    os.remove(read_only)
    with pytest.raises(CelHairError, match="layer of the shot itself"):
        Session(shot, layer=folder / "groom.usda")
    with Session(shot) as session:
        with pytest.raises(CelHairError, match="nothing is selected"):
            session.move((0, 0, 1))
        session.select(TAIL, 0, 0)
        with pytest.raises(CelHairError, match="not a positive number"):
            session.set_radius(-1.0)
        with pytest.raises(CelHairError, match="not finite"):
            session.move((np.nan, 0, 0))
        assert not session.dirty and session.undo_labels == []
    assert _bytes(folder) == before
