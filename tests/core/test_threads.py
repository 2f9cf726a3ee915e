"""The C++ kernels' thread count follows the CPUs the process may use (affinity mask,
cgroup quota), and the balancing SVD runs BLAS on one thread."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from threadpoolctl import threadpool_info

from celhair.sim import balance

AFFINITY = len(os.sched_getaffinity(0))
PRINT_COUNT = "import celhair._core as core; print(core.thread_count())"


def thread_count(*prefix: str, cgroup_root=None) -> int:
    """thread_count() of a fresh interpreter (the count is fixed once per process)."""
    env = dict(os.environ)
    env.pop("CELHAIR_CGROUP_ROOT", None)
    if cgroup_root is not None:
        env["CELHAIR_CGROUP_ROOT"] = str(cgroup_root)
    done = subprocess.run(
        [*prefix, sys.executable, "-c", PRINT_COUNT], env=env, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    return int(done.stdout)


def test_thread_count_never_exceeds_the_affinity_mask():
    from celhair import _core

    assert 1 <= _core.thread_count() <= AFFINITY


@pytest.mark.skipif(shutil.which("taskset") is None, reason="needs util-linux taskset")
def test_one_cpu_in_the_affinity_mask_gives_one_thread(tmp_path):
    assert thread_count("taskset", "-c", "0", cgroup_root=tmp_path) == 1


@pytest.mark.parametrize(
    "cpu_max, expected",
    [("100000 100000\n", 1), ("250000 100000\n", min(AFFINITY, 3)), ("max 100000\n", AFFINITY)],
)
def test_cgroup_v2_quota_caps_the_threads(tmp_path, cpu_max, expected):
    (tmp_path / "cpu.max").write_text(cpu_max)
    assert thread_count(cgroup_root=tmp_path) == expected


@pytest.mark.parametrize("quota, expected", [("100000", 1), ("-1", AFFINITY)])
def test_cgroup_v1_quota_caps_the_threads(tmp_path, quota, expected):
    folder = tmp_path / "cpu"
    folder.mkdir()
    (folder / "cpu.cfs_quota_us").write_text(quota + "\n")
    (folder / "cpu.cfs_period_us").write_text("100000\n")
    assert thread_count(cgroup_root=tmp_path) == expected


def test_balancing_svd_runs_blas_on_one_thread(monkeypatch):
    seen = []
    svd = np.linalg.svd

    def recording_svd(*args, **kwargs):
        seen.extend(info["num_threads"] for info in threadpool_info() if info["user_api"] == "blas")
        return svd(*args, **kwargs)

    monkeypatch.setattr(np.linalg, "svd", recording_svd)
    rng = np.random.default_rng(0)
    A = rng.standard_normal((4, 12, 30))
    x_true = rng.standard_normal((4, 30))
    b = np.einsum("kij,kj->ki", A, x_true)
    x = balance.pseudo_inverse_solve(A, b)
    np.testing.assert_allclose(np.einsum("kij,kj->ki", A, x), b, atol=1e-9)
    assert seen and set(seen) == {1}
