"""``celhair sim``: simulate a shot's hair into a layer of time-sampled points."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from tqdm import tqdm

from celhair.cli_types import non_negative_float, non_negative_int, positive_float
from celhair.errors import CelHairError
from celhair.fileio import open_stage
from celhair.frames import FRAMES_HELP, contiguous, parse_frames, stage_frames
from celhair.sim.params import INTEGRATORS, INTERPOLATIONS
from celhair.sim.sim_layer import shot_path_for, write_sim_layers
from celhair.sim.simulation import Simulation

EPILOG = """example:
  celhair sim out/side-tail/shot.usda --frames 1-49 -o out/side-tail/sim.usdc
  celhair render out/side-tail/sim.shot.usda ...       # the shot with the motion
  celhair sim shot.usda --frames 1-49 -o paper.usdc --integrator rk4   # paper mode (slow)
"""


def _run(args: argparse.Namespace) -> int:
    if not args.output.endswith(".usdc"):
        raise CelHairError(
            "the sim layer must be a .usdc file", file=args.output, fix="name the output OUT.usdc"
        )
    folder = Path(args.output).parent
    if not folder.is_dir():  # before minutes of simulation, not after
        raise CelHairError(
            "output folder does not exist", file=folder, fix="create it or choose another -o path"
        )
    frames = parse_frames(args.frames) if args.frames is not None else None  # before opening
    stage = open_stage(args.shot)
    frames = frames or stage_frames(None, stage)
    if frames is None:
        raise CelHairError(
            "the shot has no time range to simulate", file=args.shot, fix="pass --frames, e.g. --frames 1-49"
        )
    first, last = contiguous(frames, "a simulation")
    overrides = {}
    if args.integrator:
        overrides["integrator"] = args.integrator
    if args.time_step:
        overrides["time_step"] = args.time_step
    if args.interpolation:
        overrides["root_interpolation"] = args.interpolation
    if args.no_balance:
        overrides["balance_rest_lengths"] = False
    if args.no_two_ring:
        overrides["two_ring_springs"] = False
    if args.wisp_stiffness is not None:
        overrides["wisp_stiffness"] = args.wisp_stiffness
    start = time.perf_counter()
    sim = Simulation(stage, first, last, overrides=overrides, file=args.shot, threads=args.threads)
    for ps in sim.prims:
        if ps.balance is not None and not args.quiet:
            print(
                f"{ps.path}: rest lengths balanced (eq. 28), residual {ps.balance.residual:.3g} N "
                f"({ps.balance.relative_residual:.3g} of a mass's weight)"
            )
    total = (len(sim.frames) - 1) * len(sim.prims)
    with tqdm(total=total, desc="celhair sim", unit="frame", disable=args.quiet or total == 0) as bar:
        result = sim.run(progress=bar.update)
    integrators = sorted({ps.params.integrator for ps in sim.prims})
    doc = f"celhair sim of {Path(args.shot).name}, frames {first}-{last} ({', '.join(integrators)})"
    samples, over = write_sim_layers(stage, args.shot, result, args.output, doc)
    if not args.quiet:
        seconds = (last - first) / sim.tcps
        wall = time.perf_counter() - start
        counts = f"{result.steps} substeps, {result.contacts} contacts"
        print(f"simulated {seconds:.3g} s in {wall:.3g} s wall ({counts})")
        print(f"wrote {samples}")
        print(f"wrote {over}")
    return 0


def register(subparsers, formatter) -> None:
    parser = subparsers.add_parser(
        "sim",
        help="simulate a shot's hair into a layer of time-sampled points",
        description="Simulate every skeleton prim of SHOT with the paper's mass-spring model (1 main + 8\n"
        "auxiliary masses per node, six spring kinds, eq. 27; rest lengths balanced against gravity,\n"
        "eq. 28). The rooted nodes follow the prim's transform (the head). Parameters come from each\n"
        "prim's CelHairDynamicsAPI (schema fallbacks otherwise); the flags below override them.\n"
        "Writes OUT.usdc (time-sampled points + extent per frame) and OUT.shot.usda, which sublayers\n"
        "OUT.usdc over SHOT. SHOT and its layers are never modified.",
        epilog=EPILOG,
        formatter_class=formatter,
    )
    parser.add_argument("shot", metavar="SHOT", help="the shot to simulate (.usda/.usdc/.usd)")
    parser.add_argument(
        "--frames",
        default=None,
        help=f"{FRAMES_HELP}; a plain range, since simulation runs frame by frame (default: the shot's "
        "time range)",
    )
    parser.add_argument("-o", "--output", required=True, metavar="OUT.usdc", help="the sim layer to write")
    parser.add_argument(
        "--integrator",
        choices=INTEGRATORS,
        default=None,
        help="override celhair:dynamics:integrator; rk4 is paper mode (default: each prim's value)",
    )
    parser.add_argument(
        "--time-step",
        type=positive_float,
        default=None,
        metavar="S",
        help="override celhair:dynamics:timeStep, seconds (default: each prim's value)",
    )
    parser.add_argument(
        "--interpolation",
        choices=INTERPOLATIONS,
        default=None,
        help="override how roots and colliders move between frames (default: each prim's value)",
    )
    parser.add_argument(
        "--no-balance", action="store_true", help="do not balance rest lengths (paper fig. 17)"
    )
    parser.add_argument(
        "--no-two-ring", action="store_true", help="drop the two-ring springs (paper fig. 16)"
    )
    parser.add_argument(
        "--wisp-stiffness",
        type=non_negative_float,
        default=None,
        metavar="N_PER_M",
        help="override celhair:dynamics:wispStiffness; 0 = off (default: each prim's value)",
    )
    parser.add_argument(
        "--threads",
        type=non_negative_int,
        default=0,
        help="C++ threads (0: every CPU this process may use: affinity mask and cgroup quota)",
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")
    parser.set_defaults(run=_run)


__all__ = ["register", "shot_path_for"]
