"""``celhair import``: real hair and anime rigs into a CelHair groom."""

from __future__ import annotations

import argparse

from tqdm import tqdm

from celhair.cli_types import positive_float, positive_int
from celhair.importers.groom import write_groom
from celhair.importers.pipeline import ImportOptions, build_groom

DESCRIPTION = """Turn existing hair into a CelHair groom (skeleton curves with CelHairBlobbyAPI
under /Character/Head/Hair), choosing the reader by the file's content:
  .hair   Cem Yuksel hair file (thickness -> radius, colours -> displayColor); assumed cm, Z up
  .data   USC-HairSalon strands; assumed metres, Y up
  VRM     VRM 0.x / 1.0 spring-bone chains (.vrm/.glb or .gltf + .bin): one skeleton per chain,
          radius = hitRadius, spring parameters kept as primvars:celhair:spring:*, sphere and
          capsule colliders as Sphere/Capsule prims with PhysicsCollisionAPI; metres, Y up
  USD     every BasisCurves prim of a stage: same points and counts, radius = widths / 2
Strands keep their points unless --nodes or --tolerance resamples them; --wisps gathers dense
hair into wisps of representative strands. Without a source radius, radius is chosen from
strand spacing so that neighbouring skeletons close into one surface."""

EPILOG = """examples:
  celhair import ../shared/data/vrm/Godette_vrm_v4.vrm -o out/godette/groom.usda
  celhair import head.hair -o groom.usda --nodes 12 --wisps 40
  celhair import strands00001.data -o groom.usdc --tolerance 0.002 --wisps 60 --per-wisp 9
  celhair import curves.usda -o groom.usda --radius 0.01
"""


def _axis(text: str) -> str:
    value = text.lower()
    if value not in ("y", "z"):
        raise argparse.ArgumentTypeError(f"{text!r} is not y or z")
    return value


def _run(args: argparse.Namespace) -> int:
    options = ImportOptions(
        nodes=args.nodes,
        tolerance=args.tolerance,
        wisps=args.wisps,
        per_wisp=args.per_wisp,
        seed=args.seed,
        radius=args.radius,
        weight=args.weight,
        threshold=args.threshold,
        up=args.up,
        source_up=args.source_up,
        scale=args.scale,
    )
    with tqdm(total=2, desc="import", unit="step", disable=None, leave=False) as progress:
        groom, report = build_groom(args.file, options)
        progress.update()
        target = write_groom(groom, args.output)
        progress.update()
    dropped = f", {report.dropped} hairless strand(s) dropped" if report.dropped else ""
    colliders = f", {report.colliders} collider(s)" if report.colliders else ""
    print(
        f"wrote {target}: {report.format} file, {report.strands_read} strand(s) read{dropped} -> "
        f"{report.prims} skeleton prim(s), {report.curves} curves, {report.nodes} nodes{colliders}; "
        f"upAxis {groom.up.upper()}, metersPerUnit {groom.meters_per_unit:g}"
    )
    return 0


def register(subparsers, formatter) -> None:
    p = subparsers.add_parser(
        "import",
        help="import .hair, .data, VRM spring bones or USD curves as a groom",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=formatter,
    )
    p.add_argument("file", metavar="FILE", help="the file to import (.hair, .data, .vrm/.glb/.gltf, USD)")
    p.add_argument("-o", "--output", required=True, help="the groom to write (.usda, .usdc or .usd)")
    group = p.add_mutually_exclusive_group()
    group.add_argument(
        "--nodes",
        type=positive_int,
        default=None,
        metavar="N",
        help="resample every strand to N nodes evenly spaced by arc length (default: keep the points)",
    )
    group.add_argument(
        "--tolerance",
        type=positive_float,
        default=None,
        metavar="D",
        help="keep the fewest points that stay within D (stage units) of each strand",
    )
    p.add_argument(
        "--wisps",
        type=positive_int,
        default=None,
        metavar="M",
        help="gather strands into M wisps (k-means on root and direction) (default: no clustering)",
    )
    p.add_argument(
        "--per-wisp", type=positive_int, default=7, metavar="K", help="representative strands kept per wisp"
    )
    p.add_argument("--seed", type=int, default=0, help="seed for clustering and spacing samples")
    p.add_argument(
        "--radius",
        type=positive_float,
        default=None,
        metavar="R",
        help="node radius in stage units for every node (default: from the source, else from strand spacing)",
    )
    p.add_argument(
        "--weight", type=positive_float, default=1.0, metavar="W", help="node weight for every node"
    )
    p.add_argument("--threshold", type=positive_float, default=0.5, help="the groom's iso threshold")
    p.add_argument(
        "--up", type=_axis, metavar="{y,z}", default="z", help="up axis of the groom written (y or z)"
    )
    p.add_argument(
        "--source-up",
        type=_axis,
        metavar="{y,z}",
        default=None,
        help="up axis of a .hair/.data/USD source (default: z for .hair, y for .data, the stage's)",
    )
    p.add_argument(
        "--scale",
        type=positive_float,
        default=None,
        metavar="S",
        help="metres per source unit, written as metersPerUnit (default: 0.01 .hair, 1 .data and "
        "VRM, the stage's for USD)",
    )
    p.set_defaults(run=_run)
