"""The hair in motion: two-ring springs keep the shape (figure 16), the stable integrators
agree with paper-mode RK4 on short horizons, and results do not depend on the frame rate."""

from __future__ import annotations

import numpy as np
import pytest

from celhair.sim.params import DEFAULT_TIME_STEP
from celhair.sim.simulation import Simulation
from tests.sim.shots import TAIL, make_shot, sway, tail_skeletons

ROOTED = {"rootedNodes": 2}


def run(stage, last_frame, **overrides) -> np.ndarray:
    return Simulation(stage, 0, last_frame, overrides=overrides).run().points[TAIL]


def test_two_ring_springs_keep_the_tail_closer_to_its_rest_shape():
    """Figure 16: during the sway the shape (in the head's frame) deviates less with them.

    Without two-ring springs the default constants cannot hold the side tail's
    horizontal start against gravity (balancing would need negative rest lengths),
    so both runs use 25 times stiffer springs.
    """
    from celhair.sim.params import DynamicsParams

    stiff = {k: 25 * v for k, v in DynamicsParams.defaults().stiffness.items()}
    stage = make_shot(
        tail_skeletons(4), last_frame=24, head=sway(0.08, 0.8), dynamics={**ROOTED, "integrator": "rk4"}
    )
    deviation = {}
    for two_ring in (True, False):
        points = run(stage, 24, two_ring_springs=two_ring, stiffness=stiff)
        deviation[two_ring] = np.linalg.norm(points - points[0], axis=2).mean()
    assert deviation[False] > 0.002  # the sway really bends the tail
    assert deviation[True] < 0.8 * deviation[False]


def test_stable_integrators_agree_with_paper_rk4_on_a_short_horizon():
    """A quarter second of sway: within a tenth of the tip's travel (and 3 mm) of RK4 at the
    default substeps, and closer with smaller ones. (They damp the aux masses' fast ringing,
    which RK4 at 1e-4 s resolves, so over longer horizons the paths part.)"""
    sk = tail_skeletons(1)
    stage = make_shot(sk, last_frame=6, head=sway(), dynamics={**ROOTED, "rootInterpolation": "cubicHermite"})
    paper = run(stage, 6, integrator="rk4")
    tip_travel = np.linalg.norm(paper[:, -1] - paper[0, -1], axis=1).max()
    assert tip_travel > 0.02  # the tip moves by centimetres
    for integrator in ("bdf2", "implicitEuler"):
        errors = []
        for substeps in (1, 4):
            stable = run(stage, 6, integrator=integrator, time_step=DEFAULT_TIME_STEP[integrator] / substeps)
            errors.append(np.linalg.norm(stable - paper, axis=2).max())
        assert errors[0] < min(0.1 * tip_travel, 0.003), integrator
        assert errors[1] < errors[0] / 2, integrator


@pytest.mark.parametrize("interpolation", ["linear", "cubicHermite"])
def test_the_same_head_path_at_24_30_and_60_fps_gives_the_same_tip_paths(interpolation):
    """Tips within 1 mm at the times every rate samples (multiples of 1/6 s)."""
    tips = {}
    for fps in (24, 30, 60):
        last = fps  # one second
        stage = make_shot(
            tail_skeletons(2),
            fps=fps,
            last_frame=last,
            head=sway(0.04, 1.0),
            dynamics={**ROOTED, "rootInterpolation": interpolation},
        )
        points = run(stage, last)
        tips[fps] = points[:: fps // 6, 11::12]  # frames at t = 0, 1/6, ..., 1 s
    assert np.linalg.norm(tips[24] - tips[24][0], axis=2).max() > 0.01
    for fps in (30, 60):
        assert np.linalg.norm(tips[fps] - tips[24], axis=2).max() < 0.001


def test_stage_units_are_converted_to_si_and_back():
    """The same shot authored in centimetres moves like the one in metres (to a micrometre:
    the points are authored as float32, whose rounding differs between the two)."""
    results = {}
    for mpu in (1.0, 0.01):
        stage = make_shot(tail_skeletons(1), last_frame=6, head=sway(), dynamics=ROOTED, meters_per_unit=mpu)
        results[mpu] = run(stage, 6) * mpu
    assert np.linalg.norm(results[1.0] - results[1.0][0], axis=2).max() > 0.005
    np.testing.assert_allclose(results[0.01], results[1.0], rtol=0, atol=1e-6)
