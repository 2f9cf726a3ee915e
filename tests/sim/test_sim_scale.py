"""One 100,000-node curve sets up and steps: the model, the banded eq. 28 balance and
the C++ system stay linear in the nodes, and the memory estimate made before them lets
this size through. One substep only, to keep the test short."""

from __future__ import annotations

import numpy as np

from celhair.fileio import open_stage
from celhair.sim import balance
from celhair.sim.simulation import Simulation
from tests.render.stages import hanging_curve


def test_a_100k_node_curve_balances_and_steps_still(tmp_path):
    sim = Simulation(open_stage(hanging_curve(tmp_path, 100_000)), 1, 2)
    (ps,) = sim.prims
    assert ps.model.node_count == 100_000
    report = ps.balance
    assert report.min_rest_ratio >= balance.REST_FLOOR and np.isfinite(ps.model.rest).all()
    start = ps.x.copy()
    t0 = sim.frames[0] / sim.tcps
    ps.system.advance(
        ps.x,
        ps.v,
        t0,
        t0 + ps.params.dt,
        ps.params.dt,
        ps.params.integrator,
        ps.params.cg_tolerance,
        ps.params.cg_max_iterations,
        0,
    )
    assert np.isfinite(ps.x).all()
    # Balanced hair at rest with a still head stays put: well under a millimetre.
    moved = np.abs(ps.x - start).max()
    assert moved < 1e-3, moved
