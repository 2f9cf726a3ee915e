"""Sizes that cannot fit: refused up front with the GiB needed and available, and a
MemoryError no estimate caught still one line with exit status 2 (celhair.memory).

The commands run as subprocesses whose address space is limited (RLIMIT_AS) to what
they hold after importing celhair plus HEADROOM, so "available" is small without any
real large allocation."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from celhair import memory
from tests.render.stages import hanging_curve

HEADROOM = 512 * 2**20
TIMEOUT_S = 120
# Imports what the commands use, then caps the address space at what it holds + HEADROOM.
LIMITED = f"""
import os, resource, sys
import celhair.procedurals.cook, celhair.sim.simulation, celhair.render.frames
from celhair.cli import main
if sys.argv[1] == "no-estimates":  # let the allocation itself fail
    celhair.memory.require = lambda *args, **kwargs: None
used = int(open("/proc/self/statm").read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
resource.setrlimit(resource.RLIMIT_AS, (used + {HEADROOM}, used + {HEADROOM}))
sys.exit(main(sys.argv[2:]))
"""


def _limited_celhair(*args, estimates: bool = True) -> subprocess.CompletedProcess:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "TQDM_DISABLE": "1"}
    mode = "estimates" if estimates else "no-estimates"
    return subprocess.run(
        [sys.executable, "-c", LIMITED, mode, *map(str, args)],
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        env=env,
        cwd=Path(__file__).resolve().parents[2],
    )


def _one_line(result: subprocess.CompletedProcess) -> str:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    return lines[0]


def test_a_sim_whose_balance_cannot_fit_is_refused_with_the_numbers(tmp_path):
    # 20,000 nodes: about 1 GiB for the model and the banded balance, past the headroom.
    stage = hanging_curve(tmp_path, 20_000)
    out = tmp_path / "out.usdc"
    line = _one_line(_limited_celhair("sim", stage, "-o", out, "--frames", "1-2"))
    found = re.search(r"needs ([0-9.]+) GiB of memory, more than the ([0-9.]+) GiB available", line)
    assert found, line
    need, available = float(found.group(1)), float(found.group(2))
    assert need > available and available < HEADROOM / 2**30
    assert "20,000 nodes" in line and "/World/Hair" in line and str(stage) in line
    assert not out.exists() and not list(tmp_path.glob("out*"))


def test_a_memory_error_no_estimate_caught_is_one_line(tmp_path):
    # A lattice of ~150 M points (600 MB of floats) with the estimate switched off: the
    # allocation itself fails under the limit.
    stage = hanging_curve(tmp_path, 200)
    out = tmp_path / "mesh.usdc"
    line = _one_line(
        _limited_celhair("cook", stage, "--to", "mesh", "-o", out, "--voxel", "0.00004", estimates=False)
    )
    assert "ran out of memory" in line and "GiB available" in line
    assert not out.exists()


def test_require_names_both_numbers(monkeypatch):
    monkeypatch.setattr(memory, "limit_bytes", lambda: 3 * 2**30)
    memory.require(3 * 2**30, "this", fix="no")
    try:
        memory.require(5 * 2**30, "a thing", prim="/A", fix="make it smaller")
    except memory.CelHairError as exc:
        text = str(exc)
    else:
        raise AssertionError("not refused")
    assert "/A: a thing needs 5 GiB of memory, more than the 3 GiB available" in text
    assert text.endswith("; make it smaller")


def test_the_limit_honours_the_address_space_limit():
    script = (
        "import resource, os; from celhair import memory; "
        "used = int(open('/proc/self/statm').read().split()[0]) * os.sysconf('SC_PAGE_SIZE'); "
        "resource.setrlimit(resource.RLIMIT_AS, (used + 2**28, used + 2**28)); "
        "print(memory.limit_bytes())"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=TIMEOUT_S)
    assert result.returncode == 0, result.stderr
    assert 0 < int(result.stdout) <= 2**28


def test_the_limit_honours_a_cgroup_v2_memory_limit(tmp_path, monkeypatch):
    # The root of the (relocated) hierarchy is an ancestor of every process's cgroup.
    (tmp_path / "memory.max").write_text(f"{2**28}\n")
    (tmp_path / "memory.current").write_text(f"{2**26}\n")
    monkeypatch.setenv("CELHAIR_CGROUP_ROOT", str(tmp_path))
    assert memory.limit_bytes() == 2**28 - 2**26
    (tmp_path / "memory.max").write_text("max\n")
    assert memory.limit_bytes() > 2**28


def test_the_limit_honours_a_cgroup_v1_memory_limit(tmp_path, monkeypatch):
    if memory._own_cgroups()[1] is None:
        pytest.skip("this process has no cgroup v1 memory controller")
    folder = tmp_path / "memory"
    folder.mkdir()
    (folder / "memory.limit_in_bytes").write_text(f"{2**29}\n")
    (folder / "memory.usage_in_bytes").write_text(f"{2**27}\n")
    monkeypatch.setenv("CELHAIR_CGROUP_ROOT", str(tmp_path))
    assert memory.limit_bytes() == 2**29 - 2**27
    (folder / "memory.limit_in_bytes").write_text("9223372036854771712\n")
    assert memory.limit_bytes() > 2**29
