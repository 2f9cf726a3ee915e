"""``celhair diff``: compare two images with OpenImageIO's compare, for studios
that render stages in CI.

A pixel fails when any channel differs by more than ``fail`` (absolute); the
comparison passes when at most ``failpercent`` % of the pixels fail. Images
must have the same size and channel count.
"""

from __future__ import annotations

import dataclasses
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
    if buf.has_error or not buf.read():
        raise CelHairError(
            f"OpenImageIO cannot read it ({buf.geterror().splitlines()[0] if buf.geterror() else ''})",
            file=path,
            fix="pass an image OpenImageIO reads (EXR, PNG, TIFF, ...)",
        )
    return buf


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
