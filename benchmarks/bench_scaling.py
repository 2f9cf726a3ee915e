"""How cook, render and sim scale with the length of one skeleton: a single curve of
10,000, 100,000 (and with ``CELHAIR_BENCH_MAX_NODES=1000000``, 1,000,000) nodes.

Each command runs at each size in a process of its own (so a size that cannot fit is
refused there, reported, and takes nothing else down; peak RSS is its own). Each figure
is reported against the 10,000-node run of the same command in the same run: ``ratio``
= time(N) / time(10k), and ``per_node_ratio`` = ratio / (N / 10k), which stays near 1
when time grows linearly. The curve hangs straight down with a 1 mm wobble (nodes 2 mm
apart, radius 2 mm, tests.render.stages.hanging_curve), so its bounding box, and the
mesh lattice over it, grow with its length only; cook makes a mesh at a 2 mm voxel,
render a 64x36 frame at 1 sample per pixel, sim one frame (1/24 s, 25 substeps) with
the default bdf2 integrator, its eq. 28 balance (banded) included.

Measured on 2 shared cores (load average 5.4-6.2, other engineers' jobs), time per
node against 10k's (peak RSS):

=========  ================  ================  ==========================================
nodes      cook              render            sim
=========  ================  ================  ==========================================
10,000     1 (0.38 GB)       1 (0.38 GB)       1 (0.63 GB)
100,000    0.74 (0.70 GB)    0.39 (0.62 GB)    1.11 (3.8 GB)
1,000,000  0.50 (3.1 GB)     0.14 (1.2 GB)     refused up front: needs 46.6 GiB, 11.8 available
=========  ================  ================  ==========================================

Cook at 100,000 nodes took over 240 s before the field's cell lists, block bounds and
second-stage lists were made local to the curve (10,000 nodes: 0.8 s, was 4-7 s).

``balance`` times eq. 28 alone (robust default) on one straight hanging chain, 1 mm
apart, rooted at two nodes, with its peak traced memory (numpy's allocations): the
banded Cholesky of A A^T (bandwidth 54 rows at every length), tau bisected on its ladder
(this chain needs the last rung, 0.1: five factorisations where climbing took nine).
Same run: 100,000 nodes 0.67 of 10k's time per node (1.57 when climbing) and 0.96 of its
memory per node (3.3 GB). 1,000,000 nodes are not timed alone: the factor would need
22 GiB, so the sim refuses it before building the model."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

SIZES = (10_000, 100_000, 1_000_000)
# eq. 28 alone is timed in this process only where it fits (1M nodes: ~40 GB, refused).
BALANCE_MAX_NODES = 100_000
SPACING = 0.002
RADIUS = 0.002


def _stage(folder: Path, nodes: int) -> Path:
    from tests.render.stages import hanging_curve

    return hanging_curve(folder, nodes, SPACING, RADIUS)


def _seconds(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def _cook(stage: Path, out: Path) -> None:
    from celhair.procedurals.cook import cook

    cook(stage, "mesh", out / f"{stage.stem}.mesh.usdc", voxel=SPACING)


def _render(stage: Path, out: Path) -> None:
    from celhair.render.frames import render_range

    render_range(str(stage), str(out / f"{stage.stem}.####.exr"), frames="1", overwrite=True, progress=False)


def _sim(stage: Path, out: Path) -> None:
    from celhair.fileio import open_stage
    from celhair.sim.simulation import Simulation

    Simulation(open_stage(stage), 1, 2).run()


COMMANDS = {"cook": _cook, "render": _render, "sim": _sim}


def _one(command: str, stage: Path, out: Path) -> dict:
    """In this process: seconds and peak RSS of one command, or the line that refused it."""
    import resource

    import celhair.procedurals.cook
    import celhair.render.frames
    import celhair.sim.simulation  # noqa: F401  (imports are not timed)
    from celhair.errors import CelHairError

    try:
        seconds = _seconds(lambda: COMMANDS[command](stage, out))
    except CelHairError as exc:
        return {"refused": str(exc)}
    except MemoryError:
        return {"refused": "MemoryError (no estimate caught it)"}
    return {"seconds": seconds, "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}


def _measure(command: str, stage: Path, out: Path) -> dict:
    """One command in a process of its own, so a size that cannot fit takes nothing else
    down and each peak RSS is its own."""
    import json
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "benchmarks.bench_scaling", command, str(stage), str(out)],
        capture_output=True,
        text=True,
        cwd=Path(__file__).resolve().parents[1],
    )
    if proc.returncode != 0:
        return {"refused": f"exit {proc.returncode}: {proc.stderr.strip().splitlines()[-1:]}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _balance(nodes: int) -> tuple[float, int]:
    """Seconds and peak traced bytes of eq. 28 on one hanging chain of ``nodes`` nodes."""
    import tracemalloc

    from celhair.sim.balance import balance_rest_lengths
    from celhair.sim.hair_model import build_model
    from celhair.sim.params import DynamicsParams

    points = np.zeros((nodes, 3))
    points[:, 2] = np.arange(nodes) * -1e-3
    params = DynamicsParams.defaults().replace(rooted_nodes=2)
    model = build_model(points, np.array([nodes]), np.full(nodes, 5e-4), params, np.array([0.0, 0.0, 1.0]))
    tracemalloc.start()
    try:
        seconds = _seconds(lambda: balance_rest_lengths(model, np.array([0.0, 0.0, -9.80665])))
        return seconds, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def run() -> dict:
    limit = int(os.environ.get("CELHAIR_BENCH_MAX_NODES", "100000"))
    sizes = [n for n in SIZES if n <= limit]
    out: dict = {"load_average": os.getloadavg(), "sizes": sizes}
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        stages = {n: _stage(folder, n) for n in sizes}
        for name in COMMANDS:
            runs = {n: _measure(name, stages[n], folder) for n in sizes}
            base = runs[sizes[0]].get("seconds")
            out[name] = {}
            for n, result in runs.items():
                if "seconds" in result and base:
                    ratio = result["seconds"] / base
                    result |= {"ratio": ratio, "per_node_ratio": ratio / (n / sizes[0])}
                out[name][str(n)] = result
    balance = {n: _balance(n) for n in sizes if n <= BALANCE_MAX_NODES}
    (base_s, base_bytes), base_n = balance[sizes[0]], sizes[0]
    out["balance"] = {
        str(n): {
            "ratio": s / base_s,
            "per_node_ratio": (s / base_s) / (n / base_n),
            "peak_bytes": peak,
            "peak_per_node_ratio": (peak / base_bytes) / (n / base_n),
        }
        for n, (s, peak) in balance.items()
    }
    out["load_average_after"] = os.getloadavg()
    return out


if __name__ == "__main__":  # one measurement, in its own process (see _measure)
    import json
    import sys

    import celhair  # noqa: F401  (registers the schema plugin)

    print(json.dumps(_one(sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3]))))
