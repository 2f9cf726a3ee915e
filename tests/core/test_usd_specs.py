"""The overlay-layer helper: stage metadata a sublayer needs, relative './' sublayer
paths at the stated position, and no path of this machine in any layer that sim,
cook and track write."""

from __future__ import annotations

import pytest
from pxr import Sdf, Usd

from celhair.errors import CelHairError
from celhair.usd_specs import add_overlay, overlay_layer, sublayer_path, wrapper_layer
from tests.conftest import run_cli


def _shot(folder):
    groom = Sdf.Layer.CreateNew(str(folder / "groom.usda"))
    groom.Save()
    extra = Sdf.Layer.CreateNew(str(folder / "lights.usda"))
    extra.Save()
    shot = Sdf.Layer.CreateNew(str(folder / "shot.usda"))
    shot.subLayerPaths.append("./lights.usda")
    shot.subLayerPaths.append("./groom.usda")
    shot.pseudoRoot.SetInfo("upAxis", "Y")
    shot.pseudoRoot.SetInfo("metersPerUnit", 0.01)
    shot.pseudoRoot.SetInfo("renderSettingsPrimPath", "/Render/Settings")
    shot.defaultPrim = "Character"
    shot.timeCodesPerSecond = 30
    shot.framesPerSecond = 30
    shot.startTimeCode, shot.endTimeCode = 1001, 1040
    shot.Save()
    return shot


def test_overlay_carries_the_metadata_a_sublayer_needs(tmp_path):
    stage = Usd.Stage.Open(_shot(tmp_path))
    layer = overlay_layer(stage, doc="edits")
    info = layer.pseudoRoot
    assert info.GetInfo("upAxis") == "Y" and info.GetInfo("metersPerUnit") == 0.01
    assert info.GetInfo("renderSettingsPrimPath") == "/Render/Settings"
    assert layer.defaultPrim == "Character" and layer.documentation == "edits"
    assert layer.timeCodesPerSecond == 30 and layer.framesPerSecond == 30
    assert (layer.startTimeCode, layer.endTimeCode) == (1001, 1040)
    ranged = overlay_layer(stage, doc="", time_range=(1010, 1020), default_prim="Other")
    assert (ranged.startTimeCode, ranged.endTimeCode) == (1010, 1020) and ranged.defaultPrim == "Other"


def test_add_overlay_strongest_or_directly_above_a_named_layer(tmp_path):
    shot = _shot(tmp_path)
    groom = Sdf.Layer.FindOrOpen(str(tmp_path / "groom.usda"))
    assert add_overlay(shot, tmp_path / "edits.usda", above=groom)
    assert list(shot.subLayerPaths) == ["./lights.usda", "./edits.usda", "./groom.usda"]
    assert add_overlay(shot, tmp_path / "tracked.usda")
    assert list(shot.subLayerPaths)[0] == "./tracked.usda"
    assert not add_overlay(shot, tmp_path / "edits.usda")  # already there: unchanged
    assert len(shot.subLayerPaths) == 4
    with pytest.raises(CelHairError, match="not among its sublayers"):
        add_overlay(shot, tmp_path / "x.usda", above=tmp_path / "missing.usda")
    copy = Sdf.Layer.OpenAsAnonymous(str(tmp_path / "shot.usda"))
    (tmp_path / "sub").mkdir()
    into = tmp_path / "shot.usda"
    assert add_overlay(copy, tmp_path / "sub" / "a.usda", above="groom.usda", into_path=into)
    assert list(copy.subLayerPaths) == ["./lights.usda", "./sub/a.usda", "./groom.usda"]


def test_relative_paths_and_the_wrapper(tmp_path):
    assert sublayer_path(tmp_path / "a" / "b.usda", tmp_path / "shot.usda") == "./a/b.usda"
    assert sublayer_path(tmp_path / "b.usda", tmp_path / "a" / "shot.usda") == "../b.usda"
    stage = Usd.Stage.Open(_shot(tmp_path))
    out = tmp_path / "out"
    wrapper = wrapper_layer(stage, out / "sim.shot.usda", out / "sim.usdc", tmp_path / "shot.usda", doc="sim")
    assert list(wrapper.subLayerPaths) == ["./sim.usdc", "../shot.usda"]
    assert wrapper.timeCodesPerSecond == 30 and wrapper.defaultPrim == "Character"


def test_no_written_layer_names_this_machine(example_copy, tmp_path):
    folder = example_copy("side-tail")
    shot = folder / "shot.usda"
    out = tmp_path / "out"
    out.mkdir()
    commands = [
        ("sim", shot, "--frames", "1-3", "-o", out / "sim.usdc", "--quiet"),
        ("cook", shot, "--to", "curves", "--frames", "1-2", "-o", out / "curves.usda", "--quiet"),
        ("track", "--source", "synthetic", "--stage", shot, "--layer", out / "t.usda", "--max-frames", "30"),
    ]
    for command in commands:
        result = run_cli(*command)
        assert result.code == 0, (command, result.err)
    written = [out / "sim.usdc", out / "sim.shot.usda", out / "curves.usda", out / "t.usda", shot]
    for path in written:
        text = Sdf.Layer.OpenAsAnonymous(str(path)).ExportToString()
        assert str(tmp_path) not in text, path
    assert "./t.usda" not in Sdf.Layer.OpenAsAnonymous(str(shot)).subLayerPaths  # a folder apart
    assert "../out/t.usda" in Sdf.Layer.OpenAsAnonymous(str(shot)).subLayerPaths
