"""``celhair render`` and ``celhair diff`` on bad input: one line, exit status 2,
nothing written; and diff's verdicts."""

from __future__ import annotations

import shutil

from pxr import Sdf, Usd, UsdShade

from celhair.render.toon import ToonMaterial
from tests.conftest import run_cli
from tests.render.stages import straight, write_stage


def assert_one_line_error(result, *words):
    assert result.code == 2, (result.code, result.out, result.err)
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert len(lines) == 1, result.err
    assert "Traceback" not in result.err
    for word in words:
        assert word in lines[0], lines[0]


def test_help_lists_every_flag():
    result = run_cli("render", "--help")
    assert result.code == 0
    for flag in (
        "--output",
        "--frames",
        "--camera",
        "--res",
        "--spp",
        "--mode",
        "--field",
        "--adaptive",
        "--png",
        "--aov",
        "--threads",
        "--overwrite",
        "--ocio",
        "example:",
    ):
        assert flag in result.out
    assert "default: lipschitz" in result.out
    assert "default: skeleton" in result.out
    assert run_cli("diff", "--help").code == 0


def test_stage_without_camera(tmp_path):
    stage = write_stage(
        tmp_path / "nocam.usda", [straight(0.0, 0.02, 1.0)], 0.35, camera=False, settings=False
    )
    result = run_cli("render", stage, "-o", tmp_path / "out" / "b.exr", "--frames", "1", "-q")
    assert_one_line_error(result, "no camera", "--camera")
    assert not (tmp_path / "out" / "b.exr").exists()


def test_unknown_camera_path(tmp_path):
    stage = write_stage(tmp_path / "s.usda", [straight(0.0, 0.02, 1.0)], 0.35)
    result = run_cli("render", stage, "-o", tmp_path / "b.exr", "--frames", "1", "--camera", "/Nope", "-q")
    assert_one_line_error(result, "/Nope", "/World/Camera")
    result = run_cli(
        "render", stage, "-o", tmp_path / "b.exr", "--frames", "1", "--camera", "/World/Hair", "-q"
    )
    assert_one_line_error(result, "/World/Hair", "not a Camera")


def test_malformed_material(tmp_path):
    stage_path = write_stage(tmp_path / "s.usda", [straight(0.0, 0.02, 1.0)], 0.35, material=ToonMaterial())
    stage = Usd.Stage.Open(str(stage_path))
    shader = UsdShade.Shader(stage.GetPrimAtPath("/World/Looks/Toon/Toon"))
    shader.GetPrim().RemoveProperty("inputs:t_diffuse")
    shader.CreateInput("t_diffuse", Sdf.ValueTypeNames.String).Set("half")
    stage.Save()
    before = stage_path.read_bytes()
    result = run_cli("render", stage_path, "-o", tmp_path / "b.exr", "--frames", "1", "-q")
    assert_one_line_error(result, "/World/Looks/Toon/Toon", "inputs:t_diffuse")
    assert stage_path.read_bytes() == before
    assert not (tmp_path / "b.exr").exists()


def test_unwritable_output(tmp_path):
    stage = write_stage(tmp_path / "s.usda", [straight(0.0, 0.02, 1.0)], 0.35)
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    result = run_cli("render", stage, "-o", blocker / "b.exr", "--frames", "1", "-q")
    assert_one_line_error(result, "output folder")
    result = run_cli("render", stage, "-o", tmp_path / "b.png", "-q")
    assert_one_line_error(result, ".exr")


def test_bad_flags(tmp_path):
    stage = write_stage(tmp_path / "s.usda", [straight(0.0, 0.02, 1.0)], 0.35)
    assert_one_line_error(run_cli("render", stage, "--res", "big", "-q"), "--res")
    assert_one_line_error(run_cli("render", stage, "--frames", "3-1", "-q"), "--frames")
    assert_one_line_error(run_cli("render", stage, "--aov", "velocity", "-q"), "velocity")
    assert_one_line_error(run_cli("render", tmp_path / "missing.usda", "-q"), "no such file")


def test_diff(tmp_path):
    stage = write_stage(tmp_path / "s.usda", [straight(0.0, 0.02, 1.0)], 0.35, resolution=(32, 32))
    assert run_cli("render", stage, "-o", tmp_path / "a.exr", "--frames", "1", "-q").code == 0
    shutil.copy(tmp_path / "a.exr", tmp_path / "same.exr")
    same = run_cli("diff", tmp_path / "a.exr", tmp_path / "same.exr")
    assert same.code == 0 and "PASS" in same.out
    assert (
        run_cli("render", stage, "-o", tmp_path / "b.exr", "--frames", "1", "--no-outlines", "-q").code == 0
    )
    differ = run_cli("diff", tmp_path / "a.exr", tmp_path / "b.exr", "--fail", "0.01")
    assert differ.code == 1 and "FAIL" in differ.out
    lenient = run_cli("diff", tmp_path / "a.exr", tmp_path / "b.exr", "--fail", "0.01", "--failpercent", "50")
    assert lenient.code == 0
    assert_one_line_error(run_cli("diff", tmp_path / "a.exr", tmp_path / "nope.exr"), "no such image")
    small = write_stage(tmp_path / "t.usda", [straight(0.0, 0.02, 1.0)], 0.35, resolution=(16, 16))
    assert run_cli("render", small, "-o", tmp_path / "c.exr", "--frames", "1", "-q").code == 0
    assert_one_line_error(run_cli("diff", tmp_path / "a.exr", tmp_path / "c.exr"), "sizes differ")


def test_frame_lists_and_houdini_patterns(tmp_path):
    stage = write_stage(tmp_path / "s.usda", [straight(0.0, 0.02, 1.0)], 0.35)
    out = tmp_path / "out" / "b.$F3.exr"
    result = run_cli("render", stage, "-o", out, "--frames", "1,3", "--res", "32x18", "-q")
    assert result.code == 0, result.err
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["b.001.exr", "b.003.exr"]
