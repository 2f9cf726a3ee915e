"""Hair simulation speed on the side-tail example (48 skeletons x 12 nodes = 5184 masses):
wall seconds per simulated second of the example's sway for paper-mode RK4 (dt 1e-4 s)
and for the stable integrators at their default frame-rate substeps, against the numpy
eq. 27 oracle (``tests/sim/oracle.py``) running RK4 on the same system, the in-run baseline.
Paper-mode RK4 is also timed on the per-skeleton path (no lane batches) over the first
quarter second, to show what the lane batches gain in the same run."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from benchmarks.common import ratio
from celhair.examples import write_example
from celhair.fileio import open_stage
from celhair.sim.simulation import Simulation
from tests.sim import oracle

FRAMES = (1, 49)  # the example's 2 s of sway at 24 fps
ORACLE_STEPS = 100  # numpy RK4 steps of 1e-4 s timed (0.01 simulated s)
PER_SKELETON_LAST = 7  # frames 1..7: the first 0.25 s on the per-skeleton path


def _wall_per_sim_second(
    stage, integrator: str, last: int, lane_batches: bool = True
) -> tuple[float, Simulation]:
    sim = Simulation(stage, FRAMES[0], last, overrides={"integrator": integrator}, lane_batches=lane_batches)
    start = time.perf_counter()
    sim.run()
    wall = time.perf_counter() - start
    return wall / ((last - FRAMES[0]) / sim.tcps), sim


def run() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        write_example("side-tail", Path(tmp))
        stage = open_stage(Path(tmp) / "shot.usda")
        bdf2, sim = _wall_per_sim_second(stage, "bdf2", FRAMES[1])
        implicit, _ = _wall_per_sim_second(stage, "implicitEuler", FRAMES[1])
        rk4, _ = _wall_per_sim_second(stage, "rk4", FRAMES[1])
        rk4_single, _ = _wall_per_sim_second(stage, "rk4", PER_SKELETON_LAST, lane_batches=False)
    ps = sim.prims[0]
    model = ps.model
    x, v = model.positions.copy(), model.positions * 0.0
    start = time.perf_counter()
    oracle.rk4_advance(x, v, model, -ps.params.gravity * sim.up, ps.params.damping, 1e-4, ORACLE_STEPS)
    numpy_per_sim_second = (time.perf_counter() - start) / (ORACLE_STEPS * 1e-4)
    return {
        "system": {
            "masses": int(model.mass.size),
            "springs": int(model.springs.shape[0]),
            "simulated_s": 2.0,
        },
        "wall_s_per_simulated_s": {
            "numpy_oracle_rk4": numpy_per_sim_second,
            "rk4_paper": rk4,
            "rk4_paper_per_skeleton": rk4_single,
            "bdf2": bdf2,
            "implicit_euler": implicit,
        },
        "speedup_vs_numpy_oracle": {
            "rk4_paper": ratio(numpy_per_sim_second, rk4),
            "rk4_paper_per_skeleton": ratio(numpy_per_sim_second, rk4_single),
            "bdf2": ratio(numpy_per_sim_second, bdf2),
            "implicit_euler": ratio(numpy_per_sim_second, implicit),
        },
        "rk4_lane_batches_vs_per_skeleton": ratio(rk4_single, rk4),
        "real_time_factor": {"rk4_paper": 1.0 / rk4, "bdf2": 1.0 / bdf2, "implicit_euler": 1.0 / implicit},
    }
