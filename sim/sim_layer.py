"""The simulation's output: a layer of time-sampled points and a shot over it.

``OUT.usdc`` holds, for every skeleton prim, an ``over`` with ``points`` and
``extent`` sampled at every simulated frame, and the shot's stage metadata (up
axis, metersPerUnit, default prim, time codes per second, the frame range), so it
validates on its own. ``OUT.shot.usda`` sublayers ``OUT.usdc`` over the input
shot, so opening or rendering it shows the motion. The input layers are never
opened for writing. Both files are written to temporary names and renamed only
when both are complete.

Minimal ``OUT.shot.usda``::

    #usda 1.0
    (
        subLayers = [@./sim.usdc@, @./shot.usda@]
        startTimeCode = 1
        endTimeCode = 49
    )
"""

from __future__ import annotations

import os
from pathlib import Path

from pxr import Usd

from celhair.errors import CelHairError
from celhair.fileio import atomic_output
from celhair.schemas.skeleton import write_point_samples
from celhair.sim.simulation import SimResult
from celhair.usd_specs import overlay_layer, wrapper_layer


def shot_path_for(out: str | os.PathLike[str]) -> Path:
    """``OUT.usdc`` -> ``OUT.shot.usda`` beside it."""
    out = Path(out)
    return out.with_name(out.name.removesuffix(out.suffix) + ".shot.usda")


def write_sim_layers(
    stage: Usd.Stage, shot: str | os.PathLike[str], result: SimResult, out: str | os.PathLike[str], doc: str
) -> tuple[Path, Path]:
    """Write ``out`` (.usdc, the samples) and then ``OUT.shot.usda``; return both paths.
    ``doc`` goes into both layers and must not name files of this machine."""
    out = Path(out)
    if out.suffix != ".usdc":
        raise CelHairError("the sim layer must be a .usdc file", file=out, fix="name the output OUT.usdc")
    shot = Path(shot)
    shot_out = shot_path_for(out)
    if shot_out.resolve() == shot.resolve() or out.resolve() == shot.resolve():
        raise CelHairError(
            "the output would overwrite the input shot", file=out, fix="choose another -o path"
        )
    frames = (result.frames[0], result.frames[-1])
    samples = overlay_layer(stage, doc=doc, identifier="sim.usdc", time_range=frames)
    for path, points in result.points.items():
        write_point_samples(samples, path, [float(f) for f in result.frames], points, result.radius[path])
    over = wrapper_layer(stage, shot_out, out, shot, doc=doc, time_range=frames)
    # The inner block renames first: the samples land before the shot that names them.
    with atomic_output(shot_out) as over_temp, atomic_output(out) as samples_temp:
        for layer, temp, target in ((samples, samples_temp, out), (over, over_temp, shot_out)):
            if not layer.Export(str(temp)):
                raise CelHairError("could not write the layer", file=target, fix="check free disk space")
    return out, shot_out
