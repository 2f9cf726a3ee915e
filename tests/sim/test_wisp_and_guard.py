"""Wisp springs hold a thick wisp together; the guard stops a blown-up run, naming the
frame and prim, before anything is written."""

from __future__ import annotations

import numpy as np
import pytest

from celhair.errors import CelHairError
from celhair.sim.hair_model import WISP, build_model
from celhair.sim.params import DynamicsParams
from celhair.sim.simulation import Simulation
from tests.sim.shots import TAIL, make_shot, sway, tail_skeletons

ROOTED = {"rootedNodes": 2}


def tip_spread(points: np.ndarray, skeletons: int) -> np.ndarray:
    """Mean distance of the tips from their centre, per frame."""
    tips = points[:, 11::12]
    return np.linalg.norm(tips - tips.mean(axis=1, keepdims=True), axis=2).mean(axis=1)


def test_wisp_springs_join_neighbouring_skeletons_and_fade_to_the_tip():
    sk = tail_skeletons(6)
    params = DynamicsParams.defaults().replace(rooted_nodes=2, wisp_stiffness=5.0)
    model = build_model(sk.points, sk.counts, sk.radius, params, np.array([0.0, 0.0, 1.0]), wisp_reach=0.02)
    wisp = model.kind == WISP
    assert wisp.any()
    i, j = model.springs[wisp, 0], model.springs[wisp, 1]
    assert model.main[i].all() and model.main[j].all()
    assert (model.node_curve[i // 9] != model.node_curve[j // 9]).all()
    assert (model.node_index[i // 9] == model.node_index[j // 9]).all()
    assert model.stiffness[wisp].max() <= 5.0 and model.stiffness[wisp].min() > 0
    assert model.components.tolist() == [0, model.mass.size]  # one system now


def test_wisp_springs_keep_the_wisp_together_during_the_sway():
    stage = make_shot(tail_skeletons(6), last_frame=24, head=sway(0.08, 0.8), dynamics=ROOTED)
    loose = Simulation(stage, 0, 24).run().points[TAIL]
    held = Simulation(stage, 0, 24, overrides={"wisp_stiffness": 20.0}).run().points[TAIL]
    grown_loose = tip_spread(loose, 6) - tip_spread(loose, 6)[0]
    grown_held = tip_spread(held, 6) - tip_spread(held, 6)[0]
    assert grown_loose.max() > 0.002  # the tips split without them
    assert grown_held.max() < 0.7 * grown_loose.max()
    # still balanced: wisp springs rest at their authored length
    still = make_shot(tail_skeletons(6), last_frame=24, dynamics=ROOTED)
    points = Simulation(still, 0, 24, overrides={"wisp_stiffness": 20.0}).run().points[TAIL]
    assert np.abs(points - points[0]).max() < 1e-5


def test_a_blow_up_stops_the_run_naming_frame_and_prim():
    stage = make_shot(tail_skeletons(2), last_frame=24, head=sway(), dynamics=ROOTED)
    sim = Simulation(stage, 0, 24, overrides={"integrator": "rk4", "time_step": 4e-3}, file="shot.usda")
    with pytest.raises(CelHairError) as err:
        sim.run()
    message = str(err.value)
    assert "blew up at frame" in message and TAIL in message and "shot.usda" in message
    frame = int(message.split("blew up at frame ")[1].split()[0])
    assert 1 <= frame <= 24
