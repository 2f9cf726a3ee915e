"""Degenerate skeletons through the one check (procedurals.field.check_skeletons):
render, cook and sim give the same one-line refusal, exit status 2."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Vt

from tests.conftest import run_cli
from tests.render.stages import straight, write_stage


def _curve(points, radius=0.02):
    points = np.asarray(points, dtype=np.float64)
    return dict(points=points, radius=np.full(len(points), radius), weight=np.ones(len(points)))


CASES = {
    "zero-length curve": ([_curve([[0.1, 0, 0]] * 4)], "zero length"),
    "single-node cubic": ([_curve([[0.0, 0, 0]])], "too few vertices"),
    "radius 1e-30": ([_curve(straight(0.0, 0.02, 1.0)["points"], radius=1e-30)], "radius 1e-30"),
    "points at 1e30": ([_curve(straight(0.0, 0.02, 1.0)["points"] + 1e30)], "from the origin"),
}


def _empty_prim_stage(path):
    stage_path = write_stage(path, [straight(0.0, 0.02, 1.0)], 0.35, resolution=(16, 16))
    layer = Sdf.Layer.FindOrOpen(str(stage_path))
    prim = layer.GetPrimAtPath("/World/Hair")
    for name in (
        "points",
        "curveVertexCounts",
        "primvars:celhair:radius",
        "primvars:celhair:weight",
        "widths",
    ):
        attr = prim.attributes.get(name)
        if attr is not None:
            attr.default = (
                type(attr.default)()
                if isinstance(attr.default, Vt.Vec3fArray | Vt.IntArray | Vt.FloatArray)
                else attr.default
            )
    extent = prim.attributes.get("extent")
    if extent is not None:
        prim.RemoveProperty(extent)
    layer.Save()
    return stage_path


COMMANDS = {
    "render": lambda stage, tmp: ("render", stage, "-o", tmp / "r.exr", "--frames", "1", "-q"),
    "cook": lambda stage, tmp: ("cook", stage, "--to", "curves", "-o", tmp / "c.usda"),
    "sim": lambda stage, tmp: ("sim", stage, "--frames", "1-2", "-o", tmp / "s.usdc", "-q"),
}


@pytest.mark.parametrize("case", [*sorted(CASES), "empty prim"])
def test_every_command_refuses_a_degenerate_skeleton_alike(tmp_path, case):
    if case == "empty prim":
        stage, words = _empty_prim_stage(tmp_path / "s.usda"), "no curves"
    else:
        curves, words = CASES[case]
        stage = write_stage(tmp_path / "s.usda", curves, 0.35, resolution=(16, 16))
    messages = {}
    for name, args in COMMANDS.items():
        result = run_cli(*args(stage, tmp_path))
        lines = [line for line in result.err.splitlines() if line.strip()]
        assert result.code == 2, (name, result.code, result.err, result.out)
        assert len(lines) == 1 and "Traceback" not in result.err, (name, result.err)
        assert words in lines[0] and "/World/Hair" in lines[0], (name, lines[0])
        messages[name] = lines[0].split(": error: ", 1)[1]
    assert len(set(messages.values())) == 1, messages  # one check, one message
    assert not [p for p in tmp_path.iterdir() if p.name != "s.usda"]
