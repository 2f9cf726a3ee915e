"""Sim per shot and cook per frame on the farm, and a render that waits for its sim."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from celhair.farm.chunk import attempts_in
from tests.conftest import run_cli
from tests.farm.conftest import CELHAIR, SIDE_TAIL, TINY, run


def _points(path, prim=SIDE_TAIL):
    from pxr import Sdf

    layer = Sdf.Layer.FindOrOpen(str(path))
    attr = f"{prim}.points"
    return {t: np.asarray(layer.QueryTimeSample(attr, t)) for t in layer.ListTimeSamplesForPath(attr)}


def test_a_render_after_a_sim_waits_for_it_and_renders_the_simulated_shot(small_shot, tmp_path):
    shot = tmp_path / "shot"
    shutil.copytree(small_shot.parent, shot)
    out = tmp_path / "render"
    result = run(
        [*CELHAIR, "farm", "render", shot / "shot.usda", "--sim", tmp_path / "sim" / "sim.usdc",
         "-o", out / "st.####.exr", "--frames", "1-3", *TINY, "--chunk", "1", "--workers", "2", "-q"]
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    assert "sim: 3 frame(s) done" in result.stdout and "render: 3 frame(s) done" in result.stdout
    logs = out / "farm-logs"
    (sim,) = attempts_in(logs / "sim.0001-0003.log")
    renders = [attempts_in(logs / f"render.{f:04d}-{f:04d}.log") for f in (1, 2, 3)]
    assert all(len(r) == 1 for r in renders)
    assert all(float(r[0]["started"]) >= float(sim["ended"]) for r in renders), (sim, renders)
    # The render is of the simulated shot, and matches a local render of it.
    local = tmp_path / "local"
    code = run_cli(
        "render", tmp_path / "sim" / "sim.shot.usda", "-o", local / "st.####.exr", "--frames", "3", *TINY
    )
    assert code.code == 0, code.err
    assert run_cli("diff", out / "st.0003.exr", local / "st.0003.exr").code == 0


def test_farm_sim_runs_one_task_per_shot_and_writes_what_a_local_sim_writes(small_shot, tmp_path):
    shots = []
    for name in ("a", "b"):
        shutil.copytree(small_shot.parent, tmp_path / name)
        shots.append(tmp_path / name / "shot.usda")
    result = run([*CELHAIR, "farm", "sim", *shots, "--frames", "1-3", "--workers", "2", "-q"])
    assert result.returncode == 0, result.stdout + result.stderr
    for name in ("a", "b"):
        assert (tmp_path / name / "shot.sim.usdc").exists()
        assert (tmp_path / name / "shot.sim.shot.usda").exists()
        assert (
            len(attempts_in(tmp_path / name / "farm-logs" / f"sim-{'ab'.index(name) + 1}-shot.0001-0003.log"))
            == 1
        )
    local = run_cli("sim", shots[0], "--frames", "1-3", "-o", tmp_path / "local.usdc", "-q")
    assert local.code == 0, local.err
    farm, ref = _points(tmp_path / "a" / "shot.sim.usdc"), _points(tmp_path / "local.usdc")
    assert sorted(farm) == sorted(ref) == [1.0, 2.0, 3.0]
    for t in ref:
        np.testing.assert_array_equal(farm[t], ref[t])


def test_farm_cook_splits_by_frame_and_gathers_the_layer_a_local_cook_writes(small_shot, tmp_path):
    from pxr import Sdf

    out = tmp_path / "cook" / "curves.usdc"
    stale = tmp_path / "cook" / "curves.usdc.chunks" / "curves.0000-0000.usdc"
    stale.parent.mkdir(parents=True)
    stale.write_text("#usda 1.0\n")  # an earlier run's chunk: not gathered into this one
    result = run(
        [*CELHAIR, "farm", "cook", small_shot, "--to", "curves", "--frames", "1-5", "--chunk", "2",
         "--workers", "2", "-o", out, "-q"]
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    assert "cook: 5 frame(s) done" in result.stdout and "gather: 1 task(s) done" in result.stdout
    assert not (tmp_path / "cook" / "curves.usdc.chunks").exists()
    local = tmp_path / "local" / "curves.usdc"
    assert run_cli("cook", small_shot, "--to", "curves", "--frames", "1-5", "-o", local, "--quiet").code == 0
    farm_layer, local_layer = Sdf.Layer.FindOrOpen(str(out)), Sdf.Layer.FindOrOpen(str(local))
    assert farm_layer.startTimeCode == local_layer.startTimeCode == 1
    assert farm_layer.endTimeCode == local_layer.endTimeCode == 5
    # Sublayer paths re-anchored: both resolve to the cooked stage.
    resolve = lambda layer: (Path(layer.realPath).parent / layer.subLayerPaths[0]).resolve()  # noqa: E731
    assert resolve(farm_layer) == resolve(local_layer) == small_shot.resolve()
    sampled = []
    local_layer.Traverse(
        "/", lambda p: sampled.append(p) if local_layer.GetNumTimeSamplesForPath(p) else None
    )
    assert len(sampled) >= 3  # points, widths, extent, ...
    for path in sampled:
        times = local_layer.ListTimeSamplesForPath(path)
        assert farm_layer.ListTimeSamplesForPath(path) == times == [1.0, 2.0, 3.0, 4.0, 5.0]
        for t in times:
            assert farm_layer.QueryTimeSample(path, t) == local_layer.QueryTimeSample(path, t), (
                f"{path} at {t}"
            )
    assert run_cli("validate", out).code == 0
