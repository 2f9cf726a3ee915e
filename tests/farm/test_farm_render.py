"""celhair farm render on a real Dask engine: a LocalCluster, and a scheduler with
worker processes started here, one of which is SIGKILLed mid-chunk."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time

from celhair.farm.chunk import attempts_in
from tests.conftest import run_cli
from tests.farm.conftest import CELHAIR, TINY, pid_alive, run, stop, wait_until


def local_render(stage, out, frames: str, res: list[str]) -> None:
    result = run_cli("render", stage, "-o", out / "st.####.exr", "--frames", frames, *res, "-q")
    assert result.code == 0, result.err


def assert_identical(a, b, frames) -> None:
    for f in frames:
        name = f"st.{f:04d}.exr"
        result = run_cli("diff", a / name, b / name)
        assert result.code == 0, f"{name}: {result.out}{result.err}"


def test_local_cluster_of_2_workers_renders_8_frames_identical_to_a_local_render(examples_dir, tmp_path):
    stage = examples_dir / "side-tail" / "shot.usda"
    farm, local = tmp_path / "farm", tmp_path / "local"
    result = run(
        [*CELHAIR, "farm", "render", stage, "-o", farm / "st.####.exr", "--frames", "1-8", *TINY,
         "--workers", "2", "--chunk", "3", "-q"]
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    assert "8 frame(s) done, 0 skipped (already written), 0 failed, in 3 chunk(s)" in result.stdout
    local_render(stage, local, "1-8", TINY)
    assert sorted(p.name for p in farm.glob("*.exr")) == sorted(p.name for p in local.glob("*.exr"))
    assert_identical(farm, local, range(1, 9))
    logs = sorted(p.name for p in (farm / "farm-logs").iterdir())
    assert logs == ["render.0001-0003.log", "render.0004-0006.log", "render.0007-0008.log"]
    assert not list(farm.glob(".*tmp*")), "a temporary frame was left behind"

    # A second run finds every frame written and skips them all.
    again = run([*CELHAIR, "farm", "render", stage, "-o", farm / "st.####.exr", "--frames", "1-8", *TINY,
                 "--workers", "1", "-q"])  # fmt: skip
    assert again.returncode == 0, again.stderr
    assert "0 frame(s) done, 8 skipped" in again.stdout


def _temp_frames(folder, frames) -> bool:
    names = [p.name for p in os.scandir(folder)] if folder.exists() else []
    return any(n.startswith(f".st.{f:04d}.") and ".tmp" in n for n in names for f in frames)


def test_a_worker_sigkilled_mid_chunk_has_its_chunk_rerun_elsewhere_and_no_orphan_render(
    examples_dir, tmp_path, dask_services
):
    from distributed import Client

    stage = examples_dir / "side-tail" / "shot.usda"
    res = ["--res", "480x270", "--spp", "1"]  # big enough that an EXR write takes a while
    out, logs = tmp_path / "farm", tmp_path / "farm" / "logs"
    # A scheduler that gives up on a task at its first lost worker: the farm raises its
    # allowed-failures to --retries, or the killed chunk would fail (KilledWorker).
    services = dask_services.start(workers=2, allowed_failures=0)
    with Client(services.address, timeout=30) as client:
        client.wait_for_workers(2, timeout=60)
        assert client.run_on_scheduler(lambda dask_scheduler: dask_scheduler.allowed_failures) == 0
        farm = subprocess.Popen(
            [*CELHAIR, "farm", "render", stage, "-o", out / "st.####.exr", "--frames", "1-6", *res,
             "--chunk", "3", "--retries", "2", "--scheduler", services.address, "--logs", logs, "-q"],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True,
        )  # fmt: skip
        try:
            names = {addr: w["name"] for addr, w in client.scheduler_info()["workers"].items()}

            def chunk_writing():
                for addr, keys in client.processing().items():
                    for key in keys:
                        match = re.search(r"render\.(\d+)-(\d+)", str(key))
                        frames = range(int(match.group(1)), int(match.group(2)) + 1) if match else []
                        if match and _temp_frames(out, frames):
                            return names[addr], match.group(0)
                return None

            victim, chunk = wait_until(chunk_writing, 120, "a chunk writing a frame", interval=0.002)
            os.kill(services.workers[victim].pid, signal.SIGKILL)
            services.workers[victim].wait(timeout=10)
            output, _ = farm.communicate(timeout=240)
        finally:
            stop(farm)
        assert client.run_on_scheduler(lambda dask_scheduler: dask_scheduler.allowed_failures) == 2
    assert farm.returncode == 0, output
    assert "6 frame(s) done" in output and "0 failed" in output, output

    attempts = {log.stem: attempts_in(log) for log in logs.iterdir()}
    assert len(attempts[chunk]) == 2, attempts
    assert all(len(a) == 1 for name, a in attempts.items() if name != chunk), attempts
    killed, rerun = attempts[chunk]
    assert "ended" not in killed and rerun["status"] == "0"
    # The killed worker's render died with it (the parent-death signal): no orphan.
    wait_until(lambda: not pid_alive(int(killed["child-pid"])), 10, "the orphaned render to exit")
    time.sleep(0.1)

    local = tmp_path / "local"
    local_render(stage, local, "1-6", res)
    # Exactly the files a local run writes: the killed attempt's temporary frame was removed
    # by the re-run, and nothing half-written ever had a final name.
    assert sorted(p.name for p in out.iterdir() if p.is_file()) == [f"st.{f:04d}.exr" for f in range(1, 7)]
    assert_identical(out, local, range(1, 7))
