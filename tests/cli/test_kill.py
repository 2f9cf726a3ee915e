"""SIGKILL a render and a sim at each of their renames (celhair.fileio's injected
failure point, no sleeps), then check that the next run leaves no stale temp and
that resuming gives the uninterrupted result."""

from __future__ import annotations

import signal
import subprocess
from pathlib import Path

import pytest

from celhair.fileio import FAIL_AT_RENAME_ENV
from celhair.render.diff import compare_images
from tests.conftest import run_celhair_process
from tests.render.stages import straight, write_stage

TIMEOUT_S = 300


def _celhair(*args, cwd: Path, kill_at: int | None = None) -> subprocess.CompletedProcess:
    return run_celhair_process(
        *args, cwd=cwd, timeout=TIMEOUT_S, env={FAIL_AT_RENAME_ENV: None if kill_at is None else str(kill_at)}
    )


def _temps(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if ".pid" in p.name and ".tmp" in p.name)


RENDER_OUTPUTS = ["r.0001.exr", "r.0001.png", "r.0002.exr", "r.0002.png"]  # in rename order


@pytest.fixture(scope="module")
def render_reference(tmp_path_factory):
    folder = tmp_path_factory.mktemp("reference")
    stage = write_stage(folder / "s.usda", [straight(0.0, 0.02, 1.0)], 0.35, resolution=(32, 32))
    done = _celhair(
        "render", stage, "-o", folder / "r.####.exr", "--frames", "1-2", "--png", "-q", cwd=folder
    )
    assert done.returncode == 0, done.stderr
    return stage, folder


@pytest.mark.parametrize("kill_at", [1, 2, 3, 4])
def test_render_killed_at_each_rename_resumes_to_the_same_frames(render_reference, tmp_path, kill_at):
    stage, reference = render_reference
    args = ("render", stage, "-o", tmp_path / "r.####.exr", "--frames", "1-2", "--png", "-q")
    killed = _celhair(*args, cwd=tmp_path, kill_at=kill_at)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    present = sorted(p.name for p in tmp_path.glob("r.*"))
    assert present == sorted(RENDER_OUTPUTS[: kill_at - 1])  # nothing at a target name half-written
    assert len(_temps(tmp_path)) == 1  # the killed run's finished temp, never renamed
    resumed = _celhair(*args, cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert _temps(tmp_path) == []  # the stale temp of the dead process is gone
    for name in RENDER_OUTPUTS:
        result = compare_images(tmp_path / name, reference / name, fail=0.0, warn=0.0)
        assert result.failed == 0, name


@pytest.fixture(scope="module")
def sim_reference(tmp_path_factory):
    from celhair.examples import write_example

    folder = tmp_path_factory.mktemp("sim-reference")
    write_example("side-tail", folder / "side-tail")
    shot = folder / "side-tail" / "shot.usda"
    done = _celhair("sim", shot, "--frames", "1-3", "-o", folder / "sim.usdc", "-q", cwd=folder)
    assert done.returncode == 0, done.stderr
    return shot, folder


def _points(path: Path):
    import numpy as np

    from celhair.fileio import open_stage

    stage = open_stage(path)
    return {
        str(p.GetPath()): np.array([p.GetAttribute("points").Get(t) for t in (1, 2, 3)])
        for p in stage.Traverse()
        if p.GetAttribute("points")
    }


@pytest.mark.parametrize("kill_at", [1, 2])
def test_sim_killed_at_each_rename_writes_layer_first_and_resumes(sim_reference, tmp_path, kill_at):
    import numpy as np

    shot, reference = sim_reference
    args = ("sim", shot, "--frames", "1-3", "-o", tmp_path / "sim.usdc", "-q")
    killed = _celhair(*args, cwd=tmp_path, kill_at=kill_at)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    present = sorted(p.name for p in tmp_path.glob("sim.*"))
    # the sim layer is renamed first, the shot that names it last: never a shot without its layer
    assert present == ([] if kill_at == 1 else ["sim.usdc"])
    assert len(_temps(tmp_path)) == 3 - kill_at
    resumed = _celhair(*args, cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert _temps(tmp_path) == []
    got, want = _points(tmp_path / "sim.shot.usda"), _points(reference / "sim.shot.usda")
    assert got.keys() == want.keys() and got
    for path in want:
        np.testing.assert_array_equal(got[path], want[path])
