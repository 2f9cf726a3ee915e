"""Fixtures for the farm: HOME in a temporary folder (pyoutline writes session
folders there), a small shot that simulates in seconds, and services (a Dask
scheduler and workers) started on 127.0.0.1 and stopped by PID."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

VENV_BIN = Path(sys.executable).parent
CELHAIR = [sys.executable, "-m", "celhair"]
TINY = ["--res", "48x27", "--spp", "1"]
SIDE_TAIL = "/Character/Head/Hair/SideTail"


@pytest.fixture(autouse=True)
def farm_home(tmp_path, monkeypatch) -> Path:
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setenv("PATH", f"{VENV_BIN}{os.pathsep}{os.environ.get('PATH', '')}")
    return home


def run(args: list[str], timeout: float = 240, **kwargs) -> subprocess.CompletedProcess:
    """Run a command to its end (bounded), capturing its output."""
    return subprocess.run(
        [str(a) for a in args],
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
        **kwargs,
    )


def stop(proc: subprocess.Popen, timeout: float = 10) -> None:
    """Stop a process we started, by its PID: SIGTERM, then SIGKILL if it lingers."""
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.kill(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=timeout)


def wait_until(check, timeout: float, what: str, interval: float = 0.05):
    """Poll ``check()`` until it returns something truthy, at most ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = check()
        if value:
            return value
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def pid_alive(pid: int) -> bool:
    """A process that exists and is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")


class DaskServices:
    """A `dask scheduler` and `dask worker --no-nanny` processes on 127.0.0.1."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.scheduler: subprocess.Popen | None = None
        self.workers: dict[str, subprocess.Popen] = {}
        self.address = ""

    def _log(self, name: str):
        return open(self.folder / f"{name}.log", "w")

    def start(self, workers: int, allowed_failures: int = 3) -> DaskServices:
        self.folder.mkdir(parents=True, exist_ok=True)
        info = self.folder / "scheduler.json"
        env = dict(os.environ, DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES=str(allowed_failures))
        self.scheduler = subprocess.Popen(
            [VENV_BIN / "dask", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
             "--scheduler-file", info],
            stdout=self._log("scheduler"), stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
        )  # fmt: skip
        wait_until(lambda: info.exists() and info.stat().st_size > 0, 60, "the scheduler file")
        self.address = json.loads(info.read_text())["address"]
        for i in range(workers):
            name = f"w{i + 1}"
            self.workers[name] = subprocess.Popen(
                [VENV_BIN / "dask", "worker", self.address, "--no-nanny", "--nthreads", "1", "--name", name,
                 "--host", "127.0.0.1", "--no-dashboard", "--local-directory", self.folder / name],
                stdout=self._log(name), stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            )  # fmt: skip
        return self

    def stop(self) -> None:
        for proc in self.workers.values():
            stop(proc)
        if self.scheduler is not None:
            stop(self.scheduler)


@pytest.fixture
def dask_services(tmp_path):
    services = DaskServices(tmp_path / "dask")
    try:
        yield services
    finally:
        services.stop()


@pytest.fixture(scope="session")
def small_shot(tmp_path_factory) -> Path:
    """The side-tail shot cut down to its first 3 skeletons, rest lengths not
    balanced, so a simulation of a few frames takes seconds."""
    from pxr import Sdf, Usd

    import celhair  # noqa: F401
    from celhair.examples import side_tail, write_example
    from celhair.schemas.skeleton import Skeletons, write_skeletons
    from tests.sim.shots import tail_skeletons

    folder = tmp_path_factory.mktemp("small") / "side-tail"
    write_example("side-tail", folder)
    groom = Sdf.Layer.FindOrOpen(str(folder / "groom.usda"))
    three = tail_skeletons(3)
    write_skeletons(
        groom, [Skeletons(SIDE_TAIL, three.points, three.counts, three.radius, three.weight, three.threshold)]
    )
    side_tail.author_dynamics(groom)  # write_skeletons authored the prim's schemas anew
    balance = Sdf.AttributeSpec(
        groom.GetPrimAtPath(SIDE_TAIL),
        "celhair:dynamics:balanceRestLengths",
        Sdf.ValueTypeNames.Bool,
        Sdf.VariabilityUniform,
    )
    balance.default = False
    groom.Save()
    stage = Usd.Stage.Open(str(folder / "shot.usda"))
    prim = stage.GetPrimAtPath(SIDE_TAIL)
    assert "CelHairDynamicsAPI" in prim.GetAppliedSchemas()
    assert prim.GetAttribute("celhair:dynamics:balanceRestLengths").Get() is False
    return folder / "shot.usda"
