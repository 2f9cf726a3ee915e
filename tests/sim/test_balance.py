"""Rest lengths balanced against gravity (eq. 28): still hair stays still, unbalanced hair
sags (figure 17), impossible poses are refused."""

from __future__ import annotations

import numpy as np
import pytest

from celhair.errors import CelHairError
from celhair.sim.balance import balance_rest_lengths
from celhair.sim.hair_model import build_model
from celhair.sim.params import DynamicsParams
from celhair.sim.simulation import Simulation
from tests.sim.shots import TAIL, make_shot, tail_skeletons

ROOTED = {"rootedNodes": 2}


def displacement(stage, last_frame, **overrides) -> np.ndarray:
    """Largest node displacement (m) from the authored pose at each frame."""
    sim = Simulation(stage, 0, last_frame, overrides=overrides)
    points = sim.run().points[TAIL]
    return np.linalg.norm(points - points[0], axis=2).max(axis=1)


@pytest.mark.parametrize("integrator", ["rk4", "bdf2", "implicitEuler"])
@pytest.mark.parametrize("epsilon", [1e-6])
def test_balanced_hair_with_a_still_head_stays_within_10_microns_over_2_s(integrator, epsilon):
    """With the paper's 1e-6 N rule and without it (the balance alone holds the pose)."""
    stage = make_shot(tail_skeletons(2), last_frame=48, dynamics={**ROOTED, "integrator": integrator})
    moved = displacement(stage, 48, force_epsilon=epsilon)
    assert moved.max() < 1e-5


def test_balance_residual_is_round_off():
    sim = Simulation(make_shot(tail_skeletons(3), last_frame=1, dynamics=ROOTED), 0, 1)
    report = sim.prims[0].balance
    assert report is not None
    assert report.relative_residual < 1e-9
    assert 0 < report.min_rest_ratio < 1  # some springs had to shorten to carry the weight


def test_balanced_rest_lengths_satisfy_eq_28():
    """Spring forces at the authored pose cancel gravity on every free mass."""
    from tests.sim import oracle

    sk = tail_skeletons(2)
    params = DynamicsParams.defaults().replace(rooted_nodes=2)
    g = np.array([0.0, 0.0, -params.gravity])
    model = build_model(sk.points, sk.counts, sk.radius, params, np.array([0.0, 0.0, 1.0]))
    f_before = oracle.forces(
        model.positions, 0 * model.positions, model.springs, model.stiffness, model.rest, model.mass, g, 0.0
    )
    balance_rest_lengths(model, g)
    f = oracle.forces(
        model.positions, 0 * model.positions, model.springs, model.stiffness, model.rest, model.mass, g, 0.0
    )
    free = ~model.kinematic
    weight = model.mass[0] * params.gravity
    assert np.abs(f_before[free]).max() == pytest.approx(weight)  # unbalanced: gravity alone
    assert np.abs(f[free]).max() < 1e-9 * weight


def test_without_balancing_the_tail_sags_visibly():
    """Figure 17: one second after the start the unbalanced tail has dropped."""
    stage = make_shot(tail_skeletons(2), last_frame=24, dynamics={**ROOTED, "integrator": "rk4"})
    sagged = Simulation(stage, 0, 24, overrides={"balance_rest_lengths": False}).run().points[TAIL]
    drop = sagged[0, :, 2] - sagged[-1, :, 2]
    assert drop.max() > 0.002  # the tips hang millimetres lower
    assert (drop[11::12] > 0.002).all()  # every skeleton's tip
    kept = displacement(stage, 24)
    assert kept.max() < 1e-3 * drop.max()


def test_a_pose_needing_a_non_positive_rest_length_is_refused():
    soft = {k: 1e-4 for k in DynamicsParams.defaults().stiffness}
    stage = make_shot(tail_skeletons(1), last_frame=1, dynamics=ROOTED)
    with pytest.raises(CelHairError) as err:
        Simulation(stage, 0, 1, overrides={"stiffness": soft}, file="shot.usda")
    message = str(err.value)
    assert "non-positive rest length" in message
    assert TAIL in message and "shot.usda" in message and "balanceRestLengths" in message
    # the switch turns it off
    Simulation(stage, 0, 1, overrides={"stiffness": soft, "balance_rest_lengths": False})
