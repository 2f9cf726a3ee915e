"""An animated preview (GIF) of rendered PNG frames, written by OpenImageIO as one
subimage per frame; ``make demo`` makes the README's preview with it.

    python -m celhair.render.preview out/render/character.*.png -o preview.gif --width 480 --fps 12
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from celhair.cli_types import HelpFormatter, positive_float, positive_int
from celhair.errors import CelHairError
from celhair.fileio import atomic_output


def _frame(path: Path, width: int) -> np.ndarray:
    buf = oiio.ImageBuf(str(path))
    if buf.has_error:
        raise CelHairError(f"OpenImageIO cannot read it ({buf.geterror()})", file=path, fix="pass PNG frames")
    spec = buf.spec()
    height = max(1, round(spec.height * width / spec.width))
    small = oiio.ImageBufAlgo.resize(buf, roi=oiio.ROI(0, width, 0, height, 0, 1, 0, spec.nchannels))
    # Over white: GIF has one-bit alpha, and the README's page is light.
    rgba = small.get_pixels(oiio.FLOAT)
    if rgba.shape[2] == 4:
        a = rgba[..., 3:4]
        rgba = rgba[..., :3] * a + (1.0 - a)
    return np.ascontiguousarray(np.clip(rgba[..., :3], 0.0, 1.0), dtype=np.float32)


def write_preview(frames: list[Path], target: Path, width: int = 480, fps: float = 12.0) -> Path:
    """Write ``frames`` (PNG paths, in order) as an animated GIF ``width`` pixels wide."""
    if not frames:
        raise CelHairError("no frames to write", fix="pass the rendered PNG frames")
    pixels = [_frame(Path(f), width) for f in frames]
    h, w = pixels[0].shape[:2]
    specs = []
    for _ in pixels:
        spec = oiio.ImageSpec(w, h, 3, "uint8")
        spec.attribute("FramesPerSecond", oiio.TypeDesc("rational2i"), (int(round(fps)), 1))
        spec.attribute("oiio:LoopCount", 0)
        specs.append(spec)
    with atomic_output(target) as temp:
        out = oiio.ImageOutput.create(str(target))
        if out is None or not out.open(str(temp), specs):
            raise CelHairError(
                f"OpenImageIO cannot write a GIF ({oiio.geterror()})", file=target, fix="check -o"
            )
        for k, frame in enumerate(pixels):
            if k and not out.open(str(temp), specs[k], "AppendSubimage"):
                raise CelHairError(
                    f"OpenImageIO cannot append a frame ({out.geterror()})", file=target, fix=""
                )
            out.write_image(frame)
        out.close()
    return target


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m celhair.render.preview",
        description="Write rendered PNG frames as an animated GIF (OpenImageIO).",
        epilog="example:\n  python -m celhair.render.preview out/render/character.*.png -o preview.gif",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("frames", nargs="+", type=Path, help="PNG frames, in order")
    parser.add_argument("-o", "--output", type=Path, required=True, help="the .gif to write")
    parser.add_argument(
        "--width", type=positive_int, default=480, help="width in pixels (height keeps the aspect)"
    )
    parser.add_argument("--fps", type=positive_float, default=12.0, help="frames per second")
    args = parser.parse_args(argv)
    try:
        path = write_preview(sorted(args.frames), args.output, args.width, args.fps)
    except CelHairError as exc:
        print(f"preview: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path} ({path.stat().st_size // 1024} KiB, {len(args.frames)} frames)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
