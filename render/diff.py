"""``celhair diff``: compare two images with OpenImageIO's compare, for studios
that render stages in CI.

A pixel fails when any channel differs by more than ``fail`` (absolute); the
comparison passes when at most ``failpercent`` % of the pixels fail. Images
must have the same size and channel count.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import OpenImageIO as oiio

from celhair.errors import CelHairError


@dataclasses.dataclass(frozen=True)
class DiffResult:
    mean_error: float
    rms_error: float
    psnr: float
    max_error: float
    max_pixel: tuple[int, int, int]  # x, y, channel
    max_channel: str  # the name of that channel, e.g. "Z"
    failed: int
    warned: int
    pixels: int
    passed: bool

    @property
    def failed_percent(self) -> float:
        return 100.0 * self.failed / self.pixels if self.pixels else 0.0

    def summary(self) -> str:
        x, y, c = self.max_pixel
        return (
            f"{'PASS' if self.passed else 'FAIL'}: mean error {self.mean_error:.3g}, "
            f"RMS {self.rms_error:.3g}, "
            f"PSNR {self.psnr:.3g} dB, max {self.max_error:.3g} at ({x}, {y}) "
            f"channel {self.max_channel or c}; "
            f"{self.failed} of {self.pixels} pixels ({self.failed_percent:.3g} %) over the fail threshold"
        )


def _open(path: str | Path) -> oiio.ImageBuf:
    path = Path(path)
    if not path.is_file():
        raise CelHairError("no such image", file=path, fix="check the path")
    buf = oiio.ImageBuf(str(path))
    # read() with force pulls every pixel now, so a truncated file fails here rather
    # than inside compare; geterror() clears the error, so it is read once.
    ok = not buf.has_error and buf.read(force=True) and not buf.has_error
    if not ok:
        message = buf.geterror() or oiio.geterror()
        reason = next((line.strip() for line in message.splitlines() if line.strip()), "unreadable")
        raise CelHairError(
            f"OpenImageIO cannot read it ({reason})",
            file=path,
            fix="pass a complete image OpenImageIO reads (EXR, PNG, TIFF, ...)",
        )
    spec = buf.spec()
    if spec.width <= 0 or spec.height <= 0 or spec.nchannels <= 0:
        raise CelHairError("the image has no pixels", file=path, fix="pass a non-empty image")
    return buf


def check_thresholds(fail: float, failpercent: float, warn: float) -> None:
    """Thresholds are finite and non-negative, and a percentage lies in [0, 100]."""
    for name, value, top in (
        ("--fail", fail, None),
        ("--warn", warn, None),
        ("--failpercent", failpercent, 100.0),
    ):
        if not math.isfinite(value) or value < 0 or (top is not None and value > top):
            bound = f"between 0 and {top:g}" if top is not None else "of 0 or more"
            raise CelHairError(f"{name} {value} is not a number {bound}", fix=f"pass {name} {bound}")


def compare_images(
    a: str | Path,
    b: str | Path,
    *,
    fail: float = 1e-6,
    failpercent: float = 0.0,
    warn: float = 1e-6,
    diff_image: str | Path | None = None,
) -> DiffResult:
    """Compare image files ``a`` and ``b``; optionally write |a - b| scaled to ``diff_image``."""
    check_thresholds(fail, failpercent, warn)
    buf_a, buf_b = _open(a), _open(b)
    sa, sb = buf_a.spec(), buf_b.spec()
    if (sa.width, sa.height) != (sb.width, sb.height):
        raise CelHairError(
            f"sizes differ: {sa.width}x{sa.height} vs {sb.width}x{sb.height} ({b})",
            file=a,
            fix="compare renders of the same resolution",
        )
    if sa.nchannels != sb.nchannels:
        raise CelHairError(
            f"channel counts differ: {sa.nchannels} vs {sb.nchannels} ({b})",
            file=a,
            fix="compare images with the same channels",
        )
    result = oiio.ImageBufAlgo.compare(buf_a, buf_b, fail, warn)
    for path, buf in ((a, buf_a), (b, buf_b)):
        error = buf.geterror()
        if error:
            reason = next((line.strip() for line in error.splitlines() if line.strip()), "unreadable")
            raise CelHairError(
                f"OpenImageIO cannot compare it ({reason})", file=path, fix="pass a complete image"
            )
    pixels = sa.width * sa.height
    passed = 100.0 * result.nfail / pixels <= failpercent
    if diff_image is not None:
        from celhair.fileio import atomic_output

        diff = oiio.ImageBufAlgo.absdiff(buf_a, buf_b)
        if sa.alpha_channel >= 0:  # keep the difference visible where both are empty
            diff = oiio.ImageBufAlgo.channels(diff, tuple(range(min(3, sa.nchannels))))
        with atomic_output(diff_image) as temp:
            diff.write(str(temp))
    return DiffResult(
        mean_error=float(result.meanerror),
        rms_error=float(result.rms_error),
        psnr=float(result.PSNR),
        max_error=float(result.maxerror),
        max_pixel=(int(result.maxx), int(result.maxy), int(result.maxc)),
        max_channel=sa.channel_name(int(result.maxc)) if 0 <= result.maxc < sa.nchannels else "",
        failed=int(result.nfail),
        warned=int(result.nwarn),
        pixels=pixels,
        passed=passed,
    )
