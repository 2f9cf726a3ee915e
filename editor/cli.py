"""``celhair edit``: the skeleton editor window on a shot or groom."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from celhair.cli_types import positive_float
from celhair.errors import CelHairError


def _size(text: str) -> tuple[int, int]:
    from celhair.render.cli import _resolution

    width, height = _resolution(text)
    if width < 64 or height < 36 or width > 7680 or height > 4320:
        raise CelHairError(f"--size {text} is outside 64x36 .. 7680x4320", fix="pass e.g. --size 960x540")
    return width, height


def _has_display() -> bool:
    return bool(
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or os.environ.get("QT_QPA_PLATFORM")
    )


def _run_edit(args: argparse.Namespace) -> int:
    from celhair.editor.session import Session

    size = _size(args.size) if getattr(args, "size", None) else None
    screenshot = Path(args.screenshot) if getattr(args, "screenshot", None) else None
    if screenshot is not None and screenshot.suffix.lower() != ".png":
        raise CelHairError(
            f"--screenshot {screenshot} is not a .png path", fix="pass e.g. --screenshot editor.png"
        )
    if not _has_display():
        if screenshot is None:
            raise CelHairError(
                "no display to open the editor window on ($DISPLAY is not set)",
                fix="run it in a desktop session, or under Xvfb: xvfb-run -a celhair edit SHOT",
            )
        os.environ["QT_QPA_PLATFORM"] = "offscreen"  # a screenshot needs no screen
    try:
        import PySide6  # noqa: F401
    except ImportError:
        raise CelHairError(
            "the editor window needs PySide6", fix="pip install 'celhair[editor]' (or run make test once)"
        ) from None
    from celhair.editor.window import run_window

    session = Session(args.shot, getattr(args, "layer", None))
    try:
        return run_window(session, size=size, screenshot=screenshot, timeout=args.timeout)
    finally:
        session.close()


def register(subparsers, formatter) -> None:
    edit = subparsers.add_parser(
        "edit",
        help="open the skeleton editor window on a shot or groom",
        description="The skeleton editor: a live cel-look viewport (the renderer: coarse, then refined)\n"
        "with the skeletons drawn over it; select, move, scale, insert, delete, draw, duplicate and\n"
        "mirror skeletons, edit the threshold and the toon material. Every edit goes into the edit\n"
        "layer, sublayered directly above the groom (weaker than any sim layer); the shot gets one\n"
        "relative sublayer entry when you first save (Ctrl+S). Navigation: middle mouse orbits,\n"
        "Shift+middle pans, wheel zooms, F frames, C toggles the shot camera. Editing: left drag moves\n"
        "nodes, Ctrl+wheel scales their radius, Ctrl+left drag their weight (up x2 per 100 pixels);\n"
        "hold Space to draw a fingertip stroke (T: the fingertip dock). See the README's table.",
        epilog="example:\n"
        "  celhair edit out/side-tail/shot.usda                      # edits go to out/side-tail/edits.usda\n"
        "  celhair edit out/side-tail/sim.shot.usda --layer my-edits.usda\n"
        "  xvfb-run -a celhair edit out/side-tail/shot.usda --screenshot editor.png --size 640x360",
        formatter_class=formatter,
    )
    edit.add_argument("shot", help="a shot (which sublayers a groom) or a groom")
    edit.add_argument(
        "--layer", default=argparse.SUPPRESS, help="the edit layer (default: edits.usda beside the shot)"
    )
    edit.add_argument(
        "--size", default=argparse.SUPPRESS, help="viewport WxH (default: the render settings' resolution)"
    )
    edit.add_argument(
        "--screenshot",
        default=argparse.SUPPRESS,
        help="wait for the refined viewport, save the whole window to this PNG and exit",
    )
    edit.add_argument(
        "--timeout",
        type=positive_float,
        default=300.0,
        help="seconds --screenshot waits for the refined viewport",
    )
    edit.set_defaults(run=_run_edit)
