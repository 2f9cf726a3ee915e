"""Shared fixtures: paths to the real data in ../shared/data, example stages written
once per session, an in-process CLI runner, a subprocess one, and a stage-validity assertion."""

from __future__ import annotations

import dataclasses
import io
import os
import shutil
import subprocess
import sys
from collections.abc import Callable, Mapping
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest

import celhair  # noqa: F401  (registers the schema plugin before any stage opens)
from celhair.cli import main as cli_main
from celhair.examples import write_example

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = ROOT.parent / "shared" / "data"


@dataclasses.dataclass
class CliResult:
    code: int
    out: str
    err: str


def run_cli(*args: str) -> CliResult:
    """Run ``celhair ARGS`` in-process and capture its exit status and output."""
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            code = cli_main([str(a) for a in args])
        except SystemExit as exc:  # argparse errors and --help
            code = int(exc.code or 0)
    return CliResult(code, out.getvalue(), err.getvalue())


def run_celhair_process(
    *args,
    cwd: str | Path | None = None,
    timeout: float = 300,
    env: Mapping[str, str | None] | None = None,
    preexec_fn: Callable[[], None] | None = None,
) -> subprocess.CompletedProcess:
    """Run ``python -m celhair ARGS`` as its own process (bounded by ``timeout``), capturing its
    output: for what the in-process runner cannot show (kills, memory limits, Qt event loops).
    ``env`` entries are added to this process's environment; a value of None removes the name.
    BLAS runs on one thread so two test processes do not oversubscribe the cores."""
    child_env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "TQDM_DISABLE": "1"}
    for name, value in (env or {}).items():
        if value is None:
            child_env.pop(name, None)
        else:
            child_env[name] = value
    return subprocess.run(
        [sys.executable, "-m", "celhair", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
        preexec_fn=preexec_fn,
        env=child_env,
    )


def assert_stage_valid(path: str | Path) -> None:
    """Every registered USD validator plus celhair's finds no error in the stage."""
    from celhair.fileio import open_stage
    from celhair.schemas.validators import validate_stage

    errors = [f.line(str(path)) for f in validate_stage(open_stage(path)) if f.severity == "error"]
    assert not errors, "\n".join(errors)


def assert_time_sampled(path: str | Path, attr_path: str, start: float, end: float) -> None:
    """The attribute has a time sample at every integer frame of [start, end]."""
    from celhair.fileio import open_stage

    stage = open_stage(path)
    attr = stage.GetAttributeAtPath(attr_path)
    assert attr, f"{attr_path} missing in {path}"
    samples = set(attr.GetTimeSamples())
    missing = [f for f in range(int(start), int(end) + 1) if float(f) not in samples]
    assert not missing, f"{attr_path} lacks samples at frames {missing[:10]}"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real test data not found at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture(scope="session")
def examples_dir(tmp_path_factory) -> Path:
    """Both example stages, written once: <dir>/side-tail/{groom,shot}.usda, <dir>/split-merge/..."""
    out = tmp_path_factory.mktemp("examples")
    for name in ("side-tail", "split-merge"):
        write_example(name, out / name)
    return out


@pytest.fixture
def example_copy(examples_dir, tmp_path):
    """A private copy of one example folder that a test may modify: example_copy('side-tail')."""

    def copy(name: str) -> Path:
        dest = tmp_path / name
        shutil.copytree(examples_dir / name, dest)
        return dest

    return copy


PEDAL = "05f3:00ff"  # the Infinity IN-USB-2 foot pedal's vendor:product


@pytest.fixture(scope="session")
def pedal_session(tmp_path_factory):
    """A session file recorded from synthetic frames with pedal presses: left down
    0.4-1.2 s (one stroke) and 1.6-2.5 s (another)."""
    from celhair.tracking.hid_events import HidEvent
    from celhair.tracking.session_file import SessionWriter
    from celhair.tracking.synthetic_source import SyntheticSource

    path = tmp_path_factory.mktemp("session") / "pedal.session.zip"
    source = SyntheticSource(noise=0.0005, holes=0.01, seed=5)
    writer = SessionWriter(path, source.intrinsics, source.name)
    writer.add_device(PEDAL)
    for frame in source:
        writer.add_frame(frame)
    for t, b in ((0.4, 1), (1.2, 0), (1.6, 1), (2.5, 0)):
        writer.add_event(HidEvent(t, PEDAL, bytes([b, 0])))
    return writer.close()
