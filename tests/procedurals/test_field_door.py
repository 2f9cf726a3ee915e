"""Cook, render and sim reach the field through one door (``check_skeletons`` and
``world_arrays``): a curve the field cannot evaluate is the same one-line error,
exit status 2, in each of them, and nothing is written."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import run_cli
from tests.render.stages import straight, write_stage


def _zero_length_stage(path):
    still = dict(points=np.zeros((4, 3)), radius=np.full(4, 0.01), weight=np.ones(4))
    return write_stage(path, [straight(0.0, 0.01, 1.0), still], 0.5)


@pytest.mark.parametrize(
    "command, output",
    [
        (["cook", "{stage}", "--to", "mesh", "--voxel", "0.01", "-o", "{out}/m.usdc", "--quiet"], "m.usdc"),
        (["render", "{stage}", "-o", "{out}/beauty.####.exr", "--frames", "1", "-q"], "beauty.0001.exr"),
        (["sim", "{stage}", "--frames", "1-2", "-o", "{out}/sim.usdc", "--quiet"], "sim.usdc"),
    ],
)
def test_a_zero_length_curve_is_one_line_exit_2_everywhere(tmp_path, command, output):
    stage = _zero_length_stage(tmp_path / "hair.usda")
    before = stage.read_bytes()
    result = run_cli(*[a.format(stage=stage, out=tmp_path) for a in command])
    assert result.code == 2, (result.out, result.err)
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in result.err, result.err
    assert "curve 1 has zero length" in lines[0] and "/World/Hair" in lines[0]
    assert not (tmp_path / output).exists()
    assert stage.read_bytes() == before
