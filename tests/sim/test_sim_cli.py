"""``celhair sim`` end to end on the side-tail example: both outputs validate on their own,
points and extent are sampled at every frame, inputs stay byte-identical, bad input exits 2."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom

from celhair.fileio import open_stage
from celhair.sim.params import DYNAMICS_API, read_params
from tests.conftest import assert_stage_valid, assert_time_sampled, run_cli

PRIM = "/Character/Head/Hair/SideTail"


def digests(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    from celhair.examples import write_example

    folder = tmp_path_factory.mktemp("sim") / "side-tail"
    write_example("side-tail", folder)
    before = digests(folder)
    result = run_cli("sim", folder / "shot.usda", "--frames", "1-5", "-o", folder / "sim.usdc")
    return folder, before, result


def test_sim_writes_both_layers_and_leaves_inputs_alone(simulated):
    folder, before, result = simulated
    assert result.code == 0, result.err
    assert "residual" in result.out and "wrote" in result.out
    assert "celhair sim" in result.err  # the tqdm progress bar
    after = digests(folder)
    assert {k: after[k] for k in before} == before
    assert set(after) == set(before) | {"sim.usdc", "sim.shot.usda"}
    for name in ("sim.usdc", "sim.shot.usda"):
        assert_stage_valid(folder / name)
        assert_time_sampled(folder / name, f"{PRIM}.points", 1, 5)
        assert_time_sampled(folder / name, f"{PRIM}.extent", 1, 5)


def test_sim_layer_carries_the_shot_metadata_and_only_overs(simulated):
    folder, _, _ = simulated
    layer = Sdf.Layer.FindOrOpen(str(folder / "sim.usdc"))
    shot = Sdf.Layer.FindOrOpen(str(folder / "shot.usda"))
    assert layer.GetFileFormat().formatId == "usdc"
    for key in ("upAxis", "metersPerUnit"):
        assert layer.pseudoRoot.GetInfo(key) == shot.pseudoRoot.GetInfo(key)
    assert layer.timeCodesPerSecond == shot.timeCodesPerSecond
    assert (layer.startTimeCode, layer.endTimeCode) == (1, 5)
    assert layer.GetPrimAtPath(PRIM).specifier == Sdf.SpecifierOver
    over = Sdf.Layer.FindOrOpen(str(folder / "sim.shot.usda"))
    assert list(over.subLayerPaths) == ["./sim.usdc", "./shot.usda"]


def test_composed_shot_starts_at_the_authored_pose_and_then_moves(simulated):
    folder, _, _ = simulated
    stage = open_stage(folder / "sim.shot.usda")
    groom = open_stage(folder / "groom.usda")
    rest = np.array(UsdGeom.BasisCurves(groom.GetPrimAtPath(PRIM)).GetPointsAttr().Get())
    points = UsdGeom.BasisCurves(stage.GetPrimAtPath(PRIM)).GetPointsAttr()
    first = np.array(points.Get(Usd.TimeCode(1)))
    last = np.array(points.Get(Usd.TimeCode(5)))
    assert np.abs(first - rest).max() < 1e-6
    assert np.linalg.norm(last - rest, axis=1).max() > 0.005  # the sway moved the tail
    extent = np.array(UsdGeom.BasisCurves(stage.GetPrimAtPath(PRIM)).GetExtentAttr().Get(Usd.TimeCode(5)))
    assert (extent[0] <= last.min(axis=0)).all() and (extent[1] >= last.max(axis=0)).all()


def test_side_tail_example_carries_the_dynamics_api_and_a_collider(simulated):
    from pxr import UsdPhysics

    folder, _, _ = simulated
    stage = open_stage(folder / "groom.usda")
    tail = stage.GetPrimAtPath(PRIM)
    assert DYNAMICS_API in tail.GetAppliedSchemas()
    assert read_params(tail).rooted_nodes == 2
    assert stage.GetPrimAtPath("/Character/Head/Skull").HasAPI(UsdPhysics.CollisionAPI)


def test_help_lists_every_flag_with_an_example():
    result = run_cli("sim", "--help")
    assert result.code == 0
    for flag in (
        "--frames",
        "-o",
        "--integrator",
        "--time-step",
        "--interpolation",
        "--no-balance",
        "--no-two-ring",
        "--wisp-stiffness",
        "--threads",
        "example:",
        "rk4",
        "bdf2",
        "implicitEuler",
    ):
        assert flag in result.out, flag


@pytest.mark.parametrize(
    "args, words",
    [
        (["missing.usda", "--frames", "1-2", "-o", "{d}/a.usdc"], ["no such file"]),
        (["{shot}", "--frames", "1-2", "-o", "{d}/a.usda"], [".usdc"]),
        (["{shot}", "--frames", "1-2", "-o", "{d}/nofolder/a.usdc"], ["output folder does not exist"]),
        (
            ["{shot}", "--frames", "1-3", "-o", "{d}/a.usdc", "--integrator", "rk4", "--time-step", "0.004"],
            ["blew up at frame", PRIM],
        ),
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(example_copy, args, words):
    folder = example_copy("side-tail")
    before = digests(folder)
    result = run_cli("sim", *[a.format(d=folder, shot=folder / "shot.usda") for a in args])
    assert result.code == 2, result.err
    line = [ln for ln in result.err.splitlines() if "error:" in ln]
    assert len(line) == 1 and "Traceback" not in result.err
    for word in words:
        assert word in line[0]
    assert digests(folder) == before  # nothing written, nothing changed


def test_bad_frame_range_is_refused():
    result = run_cli("sim", "shot.usda", "--frames", "5-1", "-o", "x.usdc")
    assert result.code == 2 and "ends before it starts" in result.err
