"""``celhair track``: author skeleton strokes from depth-sensor fingertips into a layer."""

from __future__ import annotations

import argparse
import queue
import sys
from pathlib import Path

from celhair.cli_types import finite_float, non_negative_float, non_negative_int, positive_float, positive_int
from celhair.errors import CelHairError

EXAMPLES = """examples:
  celhair track --source seq:../shared/data/hand-depth-sr305/20210326-230536 --layer out/tracked.usda
  celhair track --source synthetic --stage out/side-tail/shot.usda --layer out/side-tail/tracked.usda \\
      --preview out/preview --record out/capture.session.zip
  celhair track --source session:out/capture.session.zip --stage out/side-tail/shot.usda \\
      --layer out/side-tail/tracked.usda --threshold 0.012
  celhair track --source realsense --stage shot.usda --layer tracked.usda   # pedal or space bar draws
  celhair track --undo --stage out/side-tail/shot.usda --layer out/side-tail/tracked.usda
  celhair track --list-devices
"""


def _list_devices() -> int:
    from celhair.tracking.hid_devices import KNOWN_DEVICES
    from celhair.tracking.hid_reader import describe_devices, enumerate_devices

    devices = enumerate_devices()
    if not devices:
        print("no HID devices found")
    for line in describe_devices(devices):
        print(line)
    print(
        "known devices: "
        + "; ".join(f"{m.key.upper()} {m.name} ({m.layout})" for m in KNOWN_DEVICES.values())
    )
    try:
        import pyrealsense2 as rs  # noqa: F401

        count = len(rs.context().query_devices())
        print(f"RealSense cameras attached: {count}")
    except ImportError:
        print("RealSense: pyrealsense2 is not installed (pip install 'celhair[realsense]')")
    return 0


def _params(args: argparse.Namespace):
    from celhair.tracking.capture import CaptureParams
    from celhair.tracking.fingertips import FingertipParams
    from celhair.tracking.tip_tracker import SmoothingParams

    if args.paper:
        tips = FingertipParams.paper(args.threshold)
        smoothing = SmoothingParams.paper(args.window)
    else:
        tips = FingertipParams(
            threshold=args.threshold,
            rise_tolerance=args.rise_tolerance,
            min_pixels=args.min_pixels,
            min_depth=args.min_depth,
            max_depth=args.max_depth,
            max_extent=args.max_extent,
            border=args.border,
            separate=not args.no_separate,
        )
        smoothing = SmoothingParams(window=args.window, rule=args.outlier_rule, k=args.outlier_k)
    if args.window < 1 or args.spacing <= 0 or args.lost_frames < 1:
        raise CelHairError("--window, --spacing and --lost-frames must be positive", fix="give values > 0")
    return CaptureParams(tips.check(), smoothing, spacing=args.spacing, lost_frames=args.lost_frames)


def _run(args: argparse.Namespace) -> int:
    if args.list_devices:
        return _list_devices()
    from celhair.tracking.tracked_layer import TrackedLayer

    say = lambda line: print(line, file=sys.stderr)  # noqa: E731
    if args.undo:
        tracked = TrackedLayer(args.layer, args.stage)
        if not tracked.existed:
            raise CelHairError("no tracked layer to undo in", file=args.layer, fix="check --layer")
        path = tracked.undo_last_stroke()
        tracked.save(sublayer=False)
        print(f"removed {path} from {args.layer}")
        return 0
    if not args.source:
        raise CelHairError(
            "no --source given", fix="pass --source seq:DIR, realsense, session:FILE or synthetic"
        )
    return _track(args, say)


def _track(args: argparse.Namespace, say) -> int:
    import numpy as np

    from celhair.tracking import calibration as calib
    from celhair.tracking.capture import Capture, EventFeed, run_capture
    from celhair.tracking.depth_source import open_source
    from celhair.tracking.keyboard import KeyboardReader
    from celhair.tracking.session_file import SessionSource, SessionWriter
    from celhair.tracking.tracked_layer import TrackedLayer

    params = _params(args)
    tracked = TrackedLayer(args.layer, args.stage, parent=args.parent, time=args.time)
    parent_to_world = tracked.parent_to_world()
    if args.calibration:
        calibration = calib.read_json(args.calibration)
    else:
        calibration = (
            calib.from_stage(tracked.stage, tracked.time, args.tracking_space) if args.stage else None
        )
        calibration = calibration or calib.default_calibration(parent_to_world, tracked.meters_per_unit)
    source = open_source(args.source, intrinsics_file=args.intrinsics)
    readers, live_events, devices, keyboard = [], None, [], False
    if isinstance(source, SessionSource):
        devices = source.devices
        keyboard = any(e.device == "keyboard" for e in source.events)
    elif source.live and args.hid == "auto":
        from celhair.tracking.hid_reader import open_known_devices

        live_events = queue.Queue()
        readers = open_known_devices(live_events, say)
        devices = [r.model.key for r in readers]
        if not readers and sys.stdin.isatty():
            keyboard = True
            readers.append(KeyboardReader(live_events))
            readers[-1].start()
            say("celhair track: no pedal or 3D mouse; space starts/ends a stroke, u undoes, q quits")
    feed = EventFeed(source.events, live_events)
    capture = Capture(
        calibration,
        parent_to_world,
        params,
        devices=devices,
        keyboard=keyboard,
        meters_per_unit=tracked.meters_per_unit,
        say=say,
    )
    preview = Path(args.preview) if args.preview else None
    if preview is None and capture.mode == "headless" and not args.no_preview:
        preview = Path(args.layer).with_name(Path(args.layer).stem + "_preview")
    if preview is not None:
        preview.mkdir(parents=True, exist_ok=True)
    recorder = None
    if args.record:
        recorder = SessionWriter(args.record, source.intrinsics, source.name)
        for key in devices:
            recorder.add_device(key)
    run = run_capture(
        capture,
        source,
        feed,
        preview=preview,
        recorder=recorder,
        max_frames=args.max_frames,
        readers=readers,
        say=say,
    )
    strokes, frames = run.strokes, run.frames
    if args.save_calibration and not np.allclose(capture.calibration.matrix, calibration.matrix):
        calib.write_json(capture.calibration, args.save_calibration)
    if preview is not None:
        say(f"celhair track: preview images in {preview}")
    if not strokes:
        print(f"no strokes in {frames} frames; nothing written to {args.layer}")
        return 0
    skeletons = [s.skeleton("/Stroke", weight=args.weight) for s in strokes]
    paths = tracked.add_strokes(skeletons)
    changed = tracked.save(sublayer=not args.no_sublayer)
    nodes = sum(len(s) for s in strokes)
    print(
        f"wrote {len(paths)} strokes ({nodes} nodes) from {frames} frames to {args.layer}: {', '.join(paths)}"
    )
    if changed:
        print(f"added {tracked.sublayer_entry()} to the sublayers of {args.stage}")
    return 0


def register(subparsers, formatter) -> None:
    p = subparsers.add_parser(
        "track",
        help="author skeleton strokes from depth-sensor fingertips",
        description="Track two fingertips in depth frames (paper section 9.1) and author each stroke as one "
        "skeleton curve (node = fingertip midpoint, radius = half their distance) into a layer of its own, "
        "sublayered into the shot. A pedal or 3D mouse button held down draws; with no trigger (replays, "
        "image sequences) a stroke runs while two fingertips are seen.",
        epilog=EXAMPLES,
        formatter_class=formatter,
    )
    p.add_argument("--source", help="seq:DIR | realsense | realsense:FILE.bag | session:FILE | synthetic")
    p.add_argument("--stage", help="the shot whose root layer gets the tracked layer as a sublayer")
    p.add_argument(
        "--layer", default="tracked.usda", help="the layer strokes are written into (created if absent)"
    )
    p.add_argument(
        "--no-sublayer", action="store_true", help="do not add the layer to the shot's subLayerPaths"
    )
    p.add_argument("--undo", action="store_true", help="remove the last stroke from --layer and exit")
    p.add_argument(
        "--preview", metavar="DIR", help="write per-frame PNGs (default for headless runs: LAYER_preview/)"
    )
    p.add_argument("--no-preview", action="store_true", help="no preview PNGs, even headless")
    p.add_argument("--record", metavar="FILE", help="record frames and HID events to a session file")
    p.add_argument(
        "--list-devices", action="store_true", help="list HID devices (and RealSense cameras) and exit"
    )
    p.add_argument(
        "--hid", choices=("auto", "none"), default="auto", help="open known HID devices for live sources"
    )
    p.add_argument("--intrinsics", metavar="JSON", help="sidecar for seq: (depth_unit, fx, fy, cx, cy)")
    p.add_argument(
        "--calibration", metavar="JSON", help="camera-to-world 4x4 matrix (else the stage's TrackingSpace)"
    )
    p.add_argument(
        "--tracking-space", metavar="PRIM", help="path of the TrackingSpace Xform (default: found by name)"
    )
    p.add_argument("--save-calibration", metavar="JSON", help="write the calibration after 3D mouse nudges")
    p.add_argument(
        "--parent", metavar="PRIM", help="parent of the stroke prims (default: beside the first skeleton)"
    )
    p.add_argument(
        "--time", type=finite_float, help="time code of the parent transform (default: the shot's start)"
    )
    p.add_argument(
        "--max-frames", type=non_negative_int, default=0, help="stop after this many frames (0: all)"
    )
    g = p.add_argument_group("fingertips (section 9.1; metres)")
    g.add_argument(
        "--paper", action="store_true", help="paper mode: no tolerance, speckle, border or range checks"
    )
    g.add_argument(
        "--threshold", type=positive_float, default=0.01, help="depth past the seed where a region stops"
    )
    g.add_argument(
        "--rise-tolerance",
        type=non_negative_float,
        default=0.001,
        help="how much nearer an outer pixel may be",
    )
    g.add_argument("--min-pixels", type=positive_int, default=20, help="smaller regions are speckle")
    g.add_argument("--max-extent", type=positive_float, default=0.04, help="wider regions are no fingertip")
    g.add_argument(
        "--border",
        type=non_negative_int,
        default=16,
        help="regions this near the image edge are rejected (pixels)",
    )
    g.add_argument("--no-separate", action="store_true", help="keep regions that border fingertip 1's")
    g.add_argument("--min-depth", type=non_negative_float, default=0.1, help="nearest valid depth")
    g.add_argument("--max-depth", type=non_negative_float, default=1.5, help="farthest valid depth (0: none)")
    g = p.add_argument_group("smoothing and strokes")
    g.add_argument("--window", type=positive_int, default=5, help="frames averaged per fingertip")
    g.add_argument(
        "--outlier-rule", choices=("mad", "sigma"), default="mad", help="how far samples are dropped"
    )
    g.add_argument("--outlier-k", type=positive_float, default=4.0, help="the rule's factor")
    g.add_argument(
        "--spacing", type=positive_float, default=0.01, help="metres the midpoint moves between nodes"
    )
    g.add_argument(
        "--lost-frames",
        type=positive_int,
        default=3,
        help="headless: frames without two tips that end a stroke",
    )
    g.add_argument("--weight", type=positive_float, default=1.0, help="blobby weight of every node")
    p.set_defaults(run=_run)
