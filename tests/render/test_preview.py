"""The animated preview: PNG frames in, one GIF subimage per frame out (OIIO)."""

from __future__ import annotations

import numpy as np
import OpenImageIO as oiio

from celhair.render.preview import main


def _png(path, colour):
    spec = oiio.ImageSpec(64, 36, 4, "uint8")
    buf = oiio.ImageBuf(spec)
    pixels = np.zeros((36, 64, 4), np.float32)
    pixels[..., :3] = colour
    pixels[8:28, 16:48, 3] = 1.0  # an opaque block on a transparent background
    buf.set_pixels(oiio.ROI(), pixels)
    assert buf.write(str(path))


def test_preview_writes_one_gif_frame_per_png(tmp_path):
    frames = [tmp_path / f"f.{k:04d}.png" for k in range(3)]
    for k, path in enumerate(frames):
        _png(path, (k / 2.0, 0.2, 0.8))
    out = tmp_path / "preview.gif"
    assert main([*map(str, frames), "-o", str(out), "--width", "32", "--fps", "6"]) == 0
    image = oiio.ImageInput.open(str(out))
    assert image is not None
    count = 0
    while image.seek_subimage(count, 0):
        spec = image.spec()
        assert (spec.width, spec.height) == (32, 18)
        if count == 0:  # later GIF frames may be stored as differences to the first
            pixels = image.read_image(oiio.FLOAT)
            # Transparent pixels come out white; the block keeps its colour.
            np.testing.assert_allclose(pixels[0, 0, :3], 1.0, atol=0.02)
            np.testing.assert_allclose(pixels[9, 16, 2], 0.8, atol=0.05)
        count += 1
    assert count == 3


def test_preview_of_no_readable_frame_is_one_line_and_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.png"
    bad.write_text("not an image")
    assert main([str(bad), "-o", str(tmp_path / "p.gif")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.png" in err
    assert not (tmp_path / "p.gif").exists()
