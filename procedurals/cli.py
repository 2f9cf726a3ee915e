"""``celhair cook``: polygonise the hair field, or write preview curves, for tools
that cannot evaluate it."""

from __future__ import annotations

import argparse

from celhair.cli_types import non_negative_int, positive_int
from celhair.errors import CelHairError
from celhair.frames import FRAMES_HELP


def _run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from celhair.fileio import open_stage
    from celhair.frames import parse_frames
    from celhair.procedurals.cook import cook, frame_times
    from celhair.schemas.skeleton import skeleton_prims

    frames = parse_frames(args.frames) if args.frames else None
    if args.samples < 1:
        raise CelHairError(f"--samples {args.samples} is below 1", fix="give at least 1 sample per span")
    stage = open_stage(args.stage)
    total = len(frame_times(stage, frames)) * len(skeleton_prims(stage))
    with tqdm(total=total, unit="prim-frame", desc=f"cook {args.to}", disable=args.quiet or None) as bar:
        path = cook(
            args.stage,
            args.to,
            args.output,
            frames=frames,
            voxel=args.voxel,
            mode=args.mode,
            samples=args.samples,
            threads=args.threads,
            progress=bar.update,
        )
    print(f"wrote {path}")
    return 0


def register(subparsers, formatter) -> None:
    parser = subparsers.add_parser(
        "cook",
        help="cook the hair field to a mesh or preview curves",
        description="Cook every skeleton prim of STAGE into geometry that any USD tool can show:\n"
        "  mesh    the iso-surface, polygonised per frame by marching cubes over the span\n"
        "          boxes, normals from the analytic gradient (one Mesh per skeleton prim)\n"
        "  curves  preview BasisCurves through the interpolated skeletons, widths = the\n"
        "          surface diameter of an isolated skeleton\n"
        "The output layer sublayers STAGE and adds, beside each skeleton prim, a\n"
        "GenerativeProcedural <Name>Cooked (proceduralSystem = celhair, rel celhair:sources)\n"
        "holding the geometry, time-sampled at every frame.",
        epilog="example:\n"
        "  celhair cook out/side-tail/shot.usda --to mesh --frames 1-49 --voxel 0.001 \\\n"
        "      -o out/side-tail/mesh.usdc\n"
        "  celhair cook out/split-merge/groom.usda --to curves -o out/split-merge/curves.usdc",
        formatter_class=formatter,
    )
    parser.add_argument("stage", help="the USD stage holding the skeletons (groom or shot)")
    parser.add_argument("--to", choices=["mesh", "curves"], required=True, help="what to cook")
    parser.add_argument("-o", "--output", required=True, help="the .usdc (or .usda) layer to write")
    parser.add_argument(
        "--frames",
        default=None,
        help=f"{FRAMES_HELP} (default: the stage's time code range, else default time)",
    )
    parser.add_argument("--voxel", type=float, default=0.001, help="mesh lattice spacing, in stage units")
    parser.add_argument(
        "--mode",
        choices=["default", "paper"],
        default="default",
        help="field: default (exact distance, one primitive per skeleton) or paper (eq. 9 per span)",
    )
    parser.add_argument("--samples", type=positive_int, default=4, help="curves: preview points per span")
    parser.add_argument(
        "--threads",
        type=non_negative_int,
        default=0,
        help="worker threads (0: every CPU this process may use: affinity mask and cgroup quota)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(run=_run)
