"""The foundation subcommands end to end: example, validate, info, env, and the
bad-input contract (one line, exit status 2, no file left behind)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from pxr import Usd, Vt

from celhair.schemas import PLUGIN_DIR, RADIUS
from tests.conftest import assert_stage_valid, run_cli


@pytest.mark.parametrize("name", ["side-tail", "split-merge"])
def test_examples_write_and_validate_clean(examples_dir, name):
    for file in ("groom.usda", "shot.usda"):
        assert_stage_valid(examples_dir / name / file)
    result = run_cli("validate", examples_dir / name / "groom.usda", examples_dir / name / "shot.usda")
    assert result.code == 0, result.out + result.err
    assert result.out.count(": ok") == 2


def test_side_tail_matches_the_issue(examples_dir):
    stage = Usd.Stage.Open(str(examples_dir / "side-tail" / "shot.usda"))
    from celhair.schemas.skeleton import read_skeletons

    (tail,) = read_skeletons(stage)
    assert tail.curve_count >= 40 and set(tail.counts.tolist()) == {12}
    assert stage.GetMetadata("metersPerUnit") == 1.0 and stage.GetMetadata("upAxis") == "Z"
    head = stage.GetPrimAtPath("/Character/Head")
    translate = head.GetAttribute("xformOp:translate")
    assert translate.GetNumTimeSamples() == 49  # 2 s at 24 fps, both ends included
    xs = [translate.Get(t)[0] for t in range(1, 50)]
    assert max(xs) - min(xs) > 0.05  # a visible left-right sway
    assert stage.GetTimeCodesPerSecond() == 24 and stage.GetEndTimeCode() - stage.GetStartTimeCode() == 48
    settings = stage.GetPrimAtPath(stage.GetMetadata("renderSettingsPrimPath"))
    assert tuple(settings.GetAttribute("resolution").Get()) == (960, 540)
    assert settings.GetRelationship("camera").GetTargets()[0] == "/Cameras/Main"


def test_split_merge_variants_differ_only_at_the_tips(examples_dir):
    from celhair.schemas.skeleton import read_skeletons

    stage = Usd.Stage.Open(str(examples_dir / "split-merge" / "groom.usda"))
    variant_set = stage.GetPrimAtPath("/Character/Head/Hair").GetVariantSet("tips")
    assert variant_set.GetVariantNames() == ["gathered", "spread"]
    shapes = {}
    for name in ("gathered", "spread"):
        variant_set.SetVariantSelection(name)
        (shapes[name],) = read_skeletons(stage)
    gathered, spread = shapes["gathered"], shapes["spread"]
    moved = np.linalg.norm(gathered.points - spread.points, axis=1).reshape(7, 12)
    assert moved[:, :5].max() < 1e-6  # roots identical
    assert (moved[:, -1] > 0.05).sum() == 3  # three tips spread out
    assert_stage_valid(examples_dir / "split-merge" / "groom.usda")
    stage.GetSessionLayer().Clear()


def test_info_prints_and_writes_json(examples_dir, tmp_path):
    out = tmp_path / "info.json"
    result = run_cli("info", examples_dir / "side-tail" / "shot.usda", "--json", out)
    assert result.code == 0, result.err
    assert "48 curves, 576 nodes" in result.out and "threshold 0.35" in result.out
    assert "time 1-49" in result.out
    info = json.loads(out.read_text())
    assert info["curves"] == 48 and info["skeleton_prims"][0]["path"] == "/Character/Head/Hair/SideTail"


def test_env_prints_the_plugin_path_and_the_shader_search_path():
    result = run_cli("env")
    assert result.code == 0
    assert result.out.split() == [
        f"PXR_PLUGINPATH_NAME={PLUGIN_DIR}",
        f"PXR_SDR_FS_PLUGIN_SEARCH_PATHS={PLUGIN_DIR / 'shaders'}",
        "PXR_SDR_FS_PLUGIN_ALLOWED_EXTS=usda",
    ]


@pytest.mark.parametrize("command", ["example", "validate", "info", "env"])
def test_help_shows_an_example(command):
    result = run_cli(command, "--help")
    assert result.code == 0 and "example:" in result.out


def _broken_copy(example_copy, edit) -> str:
    folder = example_copy("side-tail")
    path = folder / "groom.usda"
    stage = Usd.Stage.Open(str(path))
    edit(stage.GetPrimAtPath("/Character/Head/Hair/SideTail"))
    stage.GetRootLayer().Save()
    return str(folder / "shot.usda")


def _wrong_sizes(prim):
    prim.GetAttribute(RADIUS).Set(Vt.FloatArray([0.01] * 10))


def _nan_points(prim):
    points = np.array(prim.GetAttribute("points").Get())
    points[7] = np.nan
    prim.GetAttribute("points").Set(Vt.Vec3fArray.FromNumpy(points))


def _negative_radius(prim):
    radius = np.array(prim.GetAttribute(RADIUS).Get())
    radius[3] = -0.01
    prim.GetAttribute(RADIUS).Set(Vt.FloatArray.FromNumpy(radius))


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (_wrong_sizes, "has 10 values for 576 points"),
        (_nan_points, "point 7 is not finite"),
        (_negative_radius, "is not positive"),
    ],
)
def test_bad_skeletons_exit_2_with_one_line_and_no_output(example_copy, tmp_path, edit, message):
    shot = _broken_copy(example_copy, edit)
    out = tmp_path / "info.json"
    result = run_cli("info", shot, "--json", out)
    assert result.code == 2
    lines = result.err.strip().splitlines()
    assert len(lines) == 1, result.err
    assert "groom.usda" in lines[0] or "shot.usda" in lines[0]
    assert "/Character/Head/Hair/SideTail" in lines[0] and message in lines[0]
    assert not out.exists() and not list(tmp_path.glob(".info*"))
    # validate reports the same defect as an error finding, exit status 1
    checked = run_cli("validate", shot)
    assert checked.code == 1 and message in checked.out


def test_missing_and_non_usd_files_exit_2(tmp_path):
    missing = run_cli("info", tmp_path / "nope.usda", "--json", tmp_path / "x.json")
    assert missing.code == 2 and "no such file" in missing.err and len(missing.err.strip().splitlines()) == 1
    junk = tmp_path / "junk.usda"
    junk.write_text("this is not USD\n")
    before = junk.read_bytes()
    for command in ("info", "validate"):
        result = run_cli(command, junk)
        assert result.code == 2, result.err
        assert "not a USD file" in result.err and len(result.err.strip().splitlines()) == 1
    assert junk.read_bytes() == before
    assert not (tmp_path / "x.json").exists()


def test_unwritable_output_exits_2_and_leaves_nothing():
    # /proc refuses new folders even to root, so this holds in CI too.
    result = run_cli("example", "side-tail", "-o", "/proc/celhair-example")
    assert result.code == 2 and "cannot create the output folder" in result.err
    assert len(result.err.strip().splitlines()) == 1
    assert not os.path.exists("/proc/celhair-example")


def test_output_folder_that_is_a_file_exits_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    result = run_cli("example", "side-tail", "-o", blocker / "sub")
    assert result.code == 2 and len(result.err.strip().splitlines()) == 1
    assert blocker.read_text() == "x"


def test_failed_write_leaves_no_partial_file(tmp_path, monkeypatch):
    from pxr import Sdf

    from celhair.fileio import export_layer

    layer = Sdf.Layer.CreateAnonymous("x.usda")
    monkeypatch.setattr(Sdf.Layer, "Export", lambda self, path: False)
    with pytest.raises(Exception, match="could not write"):
        export_layer(layer, tmp_path / "x.usda")
    assert list(tmp_path.iterdir()) == []


def test_outputs_get_the_usual_file_mode(tmp_path):
    old = os.umask(0o022)
    try:
        result = run_cli("example", "side-tail", "-o", tmp_path)
    finally:
        os.umask(old)
    assert result.code == 0
    assert (tmp_path / "groom.usda").stat().st_mode & 0o777 == 0o644
