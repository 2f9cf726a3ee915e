"""Bad input to celhair farm: one clear line, exit status 2, within seconds, and
nothing submitted or written."""

from __future__ import annotations

import socket
import time

import pytest

from tests.conftest import run_cli
from tests.farm.conftest import CELHAIR, SIDE_TAIL, TINY, run


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _one_line_error(result, *words) -> None:
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2, result.stdout + result.stderr
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for word in words:
        assert word in lines[0], lines[0]


def test_an_unreachable_scheduler_is_one_line_within_seconds(examples_dir, tmp_path):
    stage = examples_dir / "side-tail" / "shot.usda"
    address = f"tcp://127.0.0.1:{_free_port()}"  # nothing listens there
    start = time.monotonic()
    result = run(
        [*CELHAIR, "farm", "render", stage, "-o", tmp_path / "st.####.exr", "--frames", "1-2", *TINY,
         "--scheduler", address],
        timeout=60,
    )  # fmt: skip
    assert time.monotonic() - start < 30
    _one_line_error(result, "cannot reach the Dask scheduler", address)
    assert not list(tmp_path.glob("*.exr"))


@pytest.mark.parametrize(
    "args, words",
    [
        (["--frames", "1-x"], ["--frames '1-x' is not a frame spec"]),
        (["--frames", "10-1"], ["ends before it starts"]),
        (["--scheduler", "farm-head:8786"], ["is not a scheduler address", "tcp://HOST:PORT"]),
        (["--camera", "/Nope"], ["/Nope"]),
    ],
)
def test_bad_flags_are_one_line_and_exit_2(examples_dir, tmp_path, args, words):
    stage = examples_dir / "side-tail" / "shot.usda"
    result = run_cli("farm", "render", stage, "-o", tmp_path / "st.####.exr", *TINY, *args)
    assert result.code == 2, result.out + result.err
    lines = result.err.strip().splitlines()
    assert len(lines) == 1, result.err
    for word in words:
        assert word in lines[0], lines[0]


def test_bad_farm_numbers_are_a_usage_error(examples_dir, tmp_path):
    stage = examples_dir / "side-tail" / "shot.usda"
    for flag, value in (("--chunk", "0"), ("--workers", "-1"), ("--retries", "-1")):
        result = run_cli("farm", "render", stage, flag, value)
        assert result.code == 2, result.err
        assert (
            result.err.strip()
            .splitlines()[-1]
            .endswith(
                f"argument {flag}: {value!r} must "
                + ("be greater than zero" if flag != "--retries" else "not be negative")
            )
        ), result.err


def test_an_unwritable_output_folder_is_one_line_and_exit_2(examples_dir, tmp_path):
    stage = examples_dir / "side-tail" / "shot.usda"
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    result = run_cli("farm", "render", stage, "-o", blocked / "st.####.exr", "--frames", "1-2", *TINY)
    assert result.code == 2 and len(result.err.strip().splitlines()) == 1, result.err
    assert "cannot create the output folder" in result.err
    sim = run_cli("farm", "sim", stage, "-o", blocked / "sim.usdc", "--frames", "1-2")
    assert sim.code == 2 and "cannot create the output folder" in sim.err, sim.err


def test_a_missing_stage_and_a_strided_sim_are_bad_input(examples_dir, tmp_path):
    missing = run_cli("farm", "render", tmp_path / "nope.usda", "-o", tmp_path / "x.####.exr")
    assert missing.code == 2 and "nope.usda: no such file" in missing.err, missing.err
    stage = examples_dir / "side-tail" / "shot.usda"
    strided = run_cli("farm", "sim", stage, "--frames", "1-9x2", "-o", tmp_path / "s.usdc")
    assert strided.code == 2 and "frame by frame" in strided.err, strided.err


def test_a_frame_that_fails_every_retry_is_reported_and_the_run_exits_1(example_copy, tmp_path):
    """Frame 2 of this shot has NaN points: every attempt of its chunk fails that frame,
    the chunk is retried K times, then the frame is reported with its error: exit 1."""
    import numpy as np
    from pxr import Sdf, Vt

    folder = example_copy("side-tail")
    groom = Sdf.Layer.FindOrOpen(str(folder / "groom.usda"))
    points = groom.GetAttributeAtPath(f"{SIDE_TAIL}.points")
    good = np.asarray(points.default, dtype=np.float32)
    bad = good.copy()
    bad[5] = np.nan
    for frame, value in ((1, good), (2, bad), (3, good)):
        groom.SetTimeSample(points.path, frame, Vt.Vec3fArray.FromNumpy(value))
    groom.Save()
    out = tmp_path / "out"
    result = run(
        [*CELHAIR, "farm", "render", folder / "shot.usda", "-o", out / "st.####.exr", "--frames", "1-3",
         *TINY, "--workers", "1", "--chunk", "3", "--retries", "1", "--logs", tmp_path / "logs", "-q"]
    )  # fmt: skip
    assert result.returncode == 1, result.stdout + result.stderr
    assert "2 frame(s) done, 0 skipped (already written), 1 failed" in result.stdout, result.stdout
    (line,) = [line for line in result.stdout.splitlines() if "frame(s) 2 failed:" in line]
    assert f"{SIDE_TAIL}: point 5 is not finite" in line, line
    from celhair.farm.chunk import attempts_in

    assert len(attempts_in(tmp_path / "logs" / "render.0001-0003.log")) == 2  # 1 + 1 retry
    assert (out / "st.0001.exr").is_file() and (out / "st.0003.exr").is_file()
    assert not (out / "st.0002.exr").exists()
