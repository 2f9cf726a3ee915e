"""Stages the editor tests build."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Sdf, Usd

from celhair.fileio import open_stage
from celhair.schemas.skeleton import read_prim, write_point_samples

TAIL = "/Character/Head/Hair/SideTail"


def write_sim_layers(shot: Path) -> Path:
    """A simulation as ``celhair sim`` lays it out beside ``shot``: sim.usdc with the side
    tail's points sampled at frames 1-3 (the rest pose sinking 1 mm a frame) and
    sim.shot.usda sublayering it over the shot. Returns sim.shot.usda."""
    stage = open_stage(shot)
    rest = read_prim(stage.GetPrimAtPath(TAIL), Usd.TimeCode.Default())
    sim = Sdf.Layer.CreateNew(str(shot.parent / "sim.usdc"))
    frames = np.stack([rest.points + [0.0, 0.0, -0.001 * k] for k in range(3)])
    write_point_samples(sim, TAIL, [1.0, 2.0, 3.0], frames, rest.radius)
    sim.Save()
    wrapper = Sdf.Layer.CreateNew(str(shot.parent / "sim.shot.usda"))
    wrapper.subLayerPaths = ["./sim.usdc", "./shot.usda"]
    wrapper.startTimeCode, wrapper.endTimeCode = 1, 3
    wrapper.Save()
    return shot.parent / "sim.shot.usda"
