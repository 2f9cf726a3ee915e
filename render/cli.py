"""``celhair render`` and ``celhair diff``."""

from __future__ import annotations

import argparse
import re

from celhair.cli_types import non_negative_float, non_negative_int, positive_int
from celhair.errors import CelHairError
from celhair.frames import FRAMES_HELP, PATTERN_HELP
from celhair.render.image import AOVS
from celhair.render.renderer import FIELDS, MAX_SPP, MODES, RenderOptions
from celhair.render.scene import MAX_SIDE


def _resolution(text: str) -> tuple[int, int]:
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text or "")
    if not match or int(match.group(1)) <= 0 or int(match.group(2)) <= 0:
        raise CelHairError(f"--res {text!r} is not WxH", fix="pass e.g. --res 1920x1080")
    return int(match.group(1)), int(match.group(2))


def _aovs(values: list[str] | None) -> tuple[str, ...]:
    if not values:
        return tuple(AOVS)
    names: list[str] = []
    for value in values:
        for name in value.split(","):
            name = name.strip()
            if name == "all":
                names += list(AOVS)
            elif name == "none":
                continue
            elif name not in AOVS:
                raise CelHairError(f"unknown AOV {name!r}", fix=f"choose from: {', '.join(AOVS)}, all, none")
            else:
                names.append(name)
    return tuple(dict.fromkeys(names))


def _run_render(args: argparse.Namespace) -> int:
    from celhair.render.frames import render_range

    if not 1 <= args.spp <= MAX_SPP:
        raise CelHairError(f"--spp {args.spp} must be 1 to {MAX_SPP}", fix=f"pass --spp 1 to {MAX_SPP}")
    if not 0 <= args.threads <= 4096:
        raise CelHairError(
            f"--threads {args.threads} must be 0 to 4096", fix="pass 0 for every CPU this process may use"
        )
    res = getattr(args, "res", None)
    result = render_range(
        args.stage,
        args.output,
        frames=getattr(args, "frames", None),
        camera=getattr(args, "camera", None),
        resolution=_resolution(res) if res else None,
        options=RenderOptions(
            mode=args.mode,
            field=args.field,
            spp=args.spp,
            adaptive=args.adaptive,
            threads=args.threads,
            seed=args.seed,
            outlines=not args.no_outlines,
        ),
        png=args.png,
        aovs=_aovs(getattr(args, "aov", None)),
        overwrite=args.overwrite,
        ocio_config=getattr(args, "ocio", None),
        progress=not args.quiet,
    )
    for path in result.written:
        print(f"wrote {path}")
    if result.skipped:
        print(
            f"skipped {len(result.skipped)} frame(s) already written (pass --overwrite to render them again)"
        )
    if result.failed:
        frames = ", ".join(f"{t:g}" for t, _ in result.failed)
        print(f"celhair render: {len(result.failed)} frame(s) failed: {frames}")
        return 1
    return 0


def _run_diff(args: argparse.Namespace) -> int:
    from celhair.render.diff import compare_images

    result = compare_images(
        args.a,
        args.b,
        fail=args.fail,
        failpercent=args.failpercent,
        warn=args.warn,
        diff_image=getattr(args, "diff_image", None),
    )
    print(result.summary())
    return 0 if result.passed else 1


def register(subparsers, formatter) -> None:
    render = subparsers.add_parser(
        "render",
        help="render a stage's hair (toon-shaded) to EXR/PNG",
        description="Render what a stage holds at each frame's time code: every CelHairBlobbyAPI curve prim\n"
        "(ray-marched blobby hair), meshes and spheres, with the paper's toon shading and outlines.\n"
        "Writes a multi-channel half EXR (beauty + AOVs + metadata) per frame,\n"
        "and a PNG preview with --png.\n"
        "Camera and resolution default to the stage's UsdRender.Settings.",
        epilog="example:\n"
        "  celhair render out/side-tail/shot.usda -o out/render/beauty.####.exr --frames 1-3 --png\n"
        "  celhair render shot.usda --mode paper --res 480x270 --spp 4 --aov N,depth,id\n"
        "  celhair render shot.usda --mode paper --field span --res 480x270\n"
        "  celhair render shot.usda --spp 4 --adaptive",
        formatter_class=formatter,
    )
    render.add_argument("stage", help="the USD stage to render")
    render.add_argument(
        "-o",
        "--output",
        default="out/beauty.####.exr",
        help=f"EXR path; {PATTERN_HELP}",
    )
    # Flags whose default is looked up in the stage say so themselves (SUPPRESS keeps
    # the formatter from printing "default: None").
    render.add_argument(
        "--frames",
        default=argparse.SUPPRESS,
        help=f"{FRAMES_HELP} (default: the stage's start..end time codes, else 1)",
    )
    render.add_argument(
        "--camera", default=argparse.SUPPRESS, help="camera prim path (default: the render settings' camera)"
    )
    render.add_argument(
        "--res",
        default=argparse.SUPPRESS,
        help=f"WxH, at most {MAX_SIDE} a side and what fits in the free memory (at most half of it) "
        "(default: the render settings' resolution)",
    )
    render.add_argument(
        "--spp",
        type=positive_int,
        default=1,
        help=f"stratified samples per pixel, 1 to {MAX_SPP} (antialiasing)",
    )
    render.add_argument(
        "--adaptive",
        action="store_true",
        help="1 sample per pixel, then the --spp samples only where neighbours differ in coverage, "
        "object, material or shading class (default: off, uniform --spp)",
    )
    render.add_argument(
        "--mode",
        choices=MODES,
        default="lipschitz",
        help="lipschitz: segment tracing + analytic normals; paper: fixed steps, bisection, eq. 17",
    )
    render.add_argument(
        "--field",
        choices=tuple(FIELDS),
        default="skeleton",
        help="summed primitives: skeleton (one per curve) or span (eq. 9 literally, bulging at nodes; "
        "with --mode paper: the paper's exact pipeline)",
    )
    render.add_argument("--png", action="store_true", help="also write a PNG preview through OpenColorIO")
    render.add_argument(
        "--aov",
        action="append",
        default=argparse.SUPPRESS,
        help=f"AOVs to write, comma separated, repeatable: {', '.join(AOVS)}, all, none (default: all)",
    )
    render.add_argument(
        "--threads",
        type=non_negative_int,
        default=0,
        help="worker threads (0: every CPU this process may use: affinity mask and cgroup quota)",
    )
    render.add_argument("--seed", type=int, default=0, help="seed of the stratified sample jitter")
    render.add_argument(
        "--ocio",
        default=argparse.SUPPRESS,
        help="OpenColorIO config (default: $OCIO, else ocio://studio-config-latest)",
    )
    render.add_argument(
        "--no-outlines", action="store_true", help="draw no outlines, whatever the materials say"
    )
    render.add_argument("--overwrite", action="store_true", help="render frames whose files already exist")
    render.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    render.set_defaults(run=_run_render)

    diff = subparsers.add_parser(
        "diff",
        help="compare two images (OpenImageIO compare); exit 1 when they differ",
        description="Compare two images with OpenImageIO's compare. A pixel fails when a channel differs by\n"
        "more than --fail; the images match when at most --failpercent % of pixels fail.\n"
        "Exit status: 0 match, 1 differ, 2 bad input.",
        epilog="example:\n"
        "  celhair diff out/beauty.0001.exr baseline/beauty.0001.exr --fail 0.004 --failpercent 0.5",
        formatter_class=formatter,
    )
    diff.add_argument("a", help="first image")
    diff.add_argument("b", help="second image")
    diff.add_argument(
        "--fail", type=non_negative_float, default=1e-6, help="per-channel difference that fails a pixel"
    )
    diff.add_argument(
        "--failpercent", type=non_negative_float, default=0.0, help="percent of pixels allowed to fail"
    )
    diff.add_argument(
        "--warn", type=non_negative_float, default=1e-6, help="per-channel difference that warns"
    )
    diff.add_argument("--diff-image", default=argparse.SUPPRESS, help="also write |A - B| to this image")
    diff.set_defaults(run=_run_diff)
