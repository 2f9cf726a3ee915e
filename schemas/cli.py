"""``celhair validate``, ``celhair info`` and ``celhair env``."""

from __future__ import annotations

import argparse
import json

from pxr import Usd, UsdGeom

from celhair.cli_types import finite_float
from celhair.fileio import atomic_output, open_stage
from celhair.schemas import plugin_path_line
from celhair.schemas.skeleton import read_prim, skeleton_prims
from celhair.schemas.validators import validate_stage


def _run_validate(args: argparse.Namespace) -> int:
    stages = [(path, open_stage(path)) for path in args.files]  # every file readable before any report
    errors = 0
    for path, stage in stages:
        findings = validate_stage(stage)
        for finding in findings:
            if finding.severity == "error" or not args.errors_only:
                print(finding.line(path))
        count = sum(f.severity == "error" for f in findings)
        errors += count
        if not args.quiet:
            print(f"{path}: {'ok' if count == 0 else f'{count} error(s)'}")
    return 1 if errors else 0


def stage_summary(stage: Usd.Stage, file: str, time: Usd.TimeCode) -> dict:
    """What a stage holds, as plain data (used by ``celhair info``)."""
    cache = UsdGeom.XformCache(time)
    prims = []
    for prim in skeleton_prims(stage):
        sk = read_prim(prim, time, file=file, xform_cache=cache)
        points = UsdGeom.BasisCurves(prim).GetPointsAttr()
        prims.append(
            {
                "path": sk.path,
                "curves": sk.curve_count,
                "nodes": sk.node_count,
                "threshold": sk.threshold,
                "radius": [float(sk.radius.min()), float(sk.radius.max())] if sk.node_count else [0.0, 0.0],
                "spline": sk.spline,
                "kernel": sk.kernel,
                "point_samples": points.GetNumTimeSamples(),
            }
        )
    has_time = stage.HasAuthoredTimeCodeRange()
    return {
        "file": file,
        "up_axis": str(UsdGeom.GetStageUpAxis(stage)),
        "meters_per_unit": UsdGeom.GetStageMetersPerUnit(stage),
        "default_prim": str(stage.GetDefaultPrim().GetPath()) if stage.GetDefaultPrim() else None,
        "time_range": [stage.GetStartTimeCode(), stage.GetEndTimeCode()] if has_time else None,
        "time_codes_per_second": stage.GetTimeCodesPerSecond(),
        "skeleton_prims": prims,
        "curves": sum(p["curves"] for p in prims),
        "nodes": sum(p["nodes"] for p in prims),
    }


def _print_summary(info: dict) -> None:
    print(info["file"])
    mpu = info["meters_per_unit"]
    print(f"  up axis {info['up_axis']}, {mpu:g} m per unit, default prim {info['default_prim']}")
    if info["time_range"]:
        start, end = info["time_range"]
        tps = info["time_codes_per_second"]
        print(f"  time {start:g}-{end:g} at {tps:g} per second ({(end - start) / tps:.2f} s)")
    else:
        print("  no time range")
    print(f"  {len(info['skeleton_prims'])} skeleton prim(s), {info['curves']} curves, {info['nodes']} nodes")
    for p in info["skeleton_prims"]:
        samples = f"{p['point_samples']} point samples" if p["point_samples"] else "static points"
        lo, hi = p["radius"]
        print(
            f"  {p['path']}: {p['curves']} curves, {p['nodes']} nodes, threshold {p['threshold']:g}, "
            f"radius {lo:.4g}-{hi:.4g}, {p['spline']}, {samples}"
        )


def _run_info(args: argparse.Namespace) -> int:
    stage = open_stage(args.stage)
    time = Usd.TimeCode.Default() if args.time is None else Usd.TimeCode(args.time)
    info = stage_summary(stage, args.stage, time)
    if args.json:
        with atomic_output(args.json) as temp:
            temp.write_text(json.dumps(info, indent=2) + "\n")
    _print_summary(info)
    return 0


def _run_env(args: argparse.Namespace) -> int:
    print(plugin_path_line())
    return 0


def register(subparsers, formatter) -> None:
    p = subparsers.add_parser(
        "validate",
        help="run every USD validator plus celhair's on stages",
        description="Run every registered USD validator (stage metadata, encapsulation, attribute\n"
        "types, ...) and celhair:SkeletonChecker on each stage; one line per problem with\n"
        "the prim path. Exit status 1 when any error is found, 2 when a file cannot be read.",
        epilog="example:\n  celhair validate out/side-tail/groom.usda out/side-tail/shot.usda",
        formatter_class=formatter,
    )
    p.add_argument("files", nargs="+", metavar="FILE", help="USD files to validate")
    p.add_argument("--errors-only", action="store_true", help="print errors, not warnings")
    p.add_argument("-q", "--quiet", action="store_true", help="no per-file summary line")
    p.set_defaults(run=_run_validate)

    p = subparsers.add_parser(
        "info",
        help="print what a stage holds",
        description="Print a stage's skeleton prims with curve and node counts, threshold and radius\n"
        "range, and the stage's time range, units and up axis.",
        epilog="example:\n  celhair info out/side-tail/shot.usda --json out/side-tail/info.json",
        formatter_class=formatter,
    )
    p.add_argument("stage", metavar="STAGE", help="USD file to inspect")
    p.add_argument(
        "--time", type=finite_float, default=None, help="time code to read (default: the default time code)"
    )
    p.add_argument("--json", metavar="OUT", default=None, help="also write the summary as JSON to OUT")
    p.set_defaults(run=_run_info)

    p = subparsers.add_parser(
        "env",
        help="print the PXR_PLUGINPATH_NAME line for usdview and DCCs",
        description="Print the environment line that makes other USD sessions (usdview, DCCs) load\n"
        "the CelHair schema plugin.",
        epilog="example:\n"
        '  eval "export $(celhair env)"   # then, where installed: usdview out/side-tail/shot.usda\n'
        "(usd-core ships no usdview: it comes with a full OpenUSD build or a DCC's bundle)",
        formatter_class=formatter,
    )
    p.set_defaults(run=_run_env)


__all__ = ["register", "stage_summary"]
