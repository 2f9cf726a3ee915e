"""The character example's costs, as ratios in one run: render seconds per
1280x720 frame (lipschitz, outlines off, as bench_render) at 1 and 4 samples per
pixel, beside the full-head benchmark groom (bench_render's ``full-head``) at the
same resolution and Embree's native round Bezier curves over the character's own
skeletons; and simulation seconds per simulated second of the character's shot
(bdf2, the default) beside the side-tail example's, with real-time factors.
Wall and CPU seconds (all threads) are both given; ``load_average`` says how
shared the machine was."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

from benchmarks.bench_render import _measure, full_head_groom
from benchmarks.common import ratio

RESOLUTION = (1280, 720)
SIM_FRAMES = (1, 13)  # half a second of the shot


def _render(shot: Path, spp: int = 1) -> tuple[dict, dict]:
    from celhair.fileio import open_stage
    from celhair.render.renderer import RenderOptions, render_frame
    from celhair.render.scene import read_scene

    stage = open_stage(shot)
    scene = read_scene(stage, 1.0, file=str(shot), resolution=RESOLUTION)
    one = _measure(scene, "lipschitz", 1)
    native = _measure(scene, "native", 1)
    start, c0 = time.perf_counter(), time.process_time()
    render_frame(scene, RenderOptions(spp=spp, outlines=False))
    multi = {"seconds": time.perf_counter() - start, "cpu_seconds": time.process_time() - c0}
    return {"spp1": one, f"spp{spp}": multi}, native


def _sim(shot: Path) -> dict:
    from celhair.fileio import open_stage
    from celhair.sim.simulation import Simulation

    sim = Simulation(open_stage(shot), *SIM_FRAMES)
    start, c0 = time.perf_counter(), time.process_time()
    sim.run()
    simulated = (SIM_FRAMES[1] - SIM_FRAMES[0]) / sim.tcps
    return {
        "masses": int(sum(p.model.mass.size for p in sim.prims)),
        "wall_s_per_simulated_s": (time.perf_counter() - start) / simulated,
        "cpu_s_per_simulated_s": (time.process_time() - c0) / simulated,
    }


def run() -> dict:
    from celhair.examples import write_example

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        write_example("character", tmp / "character")
        write_example("side-tail", tmp / "side-tail")
        (tmp / "full-head").mkdir()
        head = full_head_groom(tmp / "full-head")
        character, native = _render(tmp / "character" / "shot.usda", spp=4)
        full_head, _ = _render(head, spp=1)
        sim = {
            "character": _sim(tmp / "character" / "shot.usda"),
            "side-tail": _sim(tmp / "side-tail" / "shot.usda"),
        }
    one, four = character["spp1"], character["spp4"]
    return {
        "resolution": f"{RESOLUTION[0]}x{RESOLUTION[1]}",
        "threads": os.cpu_count(),
        "load_average": os.getloadavg()[0],
        "render": {
            "character_spp1": one,
            "character_spp4": four,
            "character_native_round_bezier_spp1": native,
            "full_head_spp1": full_head["spp1"],
        },
        "render_ratios_cpu": {
            "character_spp1_vs_native_round_bezier": ratio(native["cpu_seconds"], one["cpu_seconds"]),
            "character_spp1_vs_full_head_spp1": ratio(full_head["spp1"]["cpu_seconds"], one["cpu_seconds"]),
            "character_spp4_vs_spp1": ratio(one["cpu_seconds"], four["cpu_seconds"]),
        },
        "sim": sim,
        "sim_ratios": {
            "character_vs_side_tail_cpu": ratio(
                sim["side-tail"]["cpu_s_per_simulated_s"], sim["character"]["cpu_s_per_simulated_s"]
            ),
            "character_real_time_factor_wall": 1.0 / sim["character"]["wall_s_per_simulated_s"],
        },
    }
