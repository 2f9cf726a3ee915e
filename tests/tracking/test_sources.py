"""Depth sources: the real SR305 frames, 16-bit PNG / EXR sequences written and read
back through OpenImageIO, session files, the synthetic source, RealSense's absence."""

from __future__ import annotations

import json
import sys

import numpy as np
import OpenImageIO as oiio
import pytest

from celhair.errors import CelHairError
from celhair.tracking.depth_source import open_source
from celhair.tracking.hid_events import HidEvent
from celhair.tracking.image_sequence import ImageSequenceSource
from celhair.tracking.session_file import SessionSource, SessionWriter
from celhair.tracking.synthetic_source import SyntheticSource
from tests.conftest import run_cli

SEQUENCES = ("20210326-230536", "20210326-231615")


def _raw_png(path) -> np.ndarray:
    inp = oiio.ImageInput.open(str(path))
    raw = inp.read_image(0, 0, 0, 1, "uint16")
    inp.close()
    return np.asarray(raw).reshape(480, 640)


def test_real_frames_load_at_the_right_scale(shared_data):
    valid_all = []
    for name in SEQUENCES:
        valid_all += _check_sequence(shared_data / "hand-depth-sr305" / name)
    assert sum(v.size for v in valid_all) and len(valid_all) == 19
    # the data's README: median valid depth about 0.72 m
    assert np.median(np.concatenate(valid_all)) == pytest.approx(0.72, abs=0.03)  # 0.697 pooled


def _check_sequence(folder) -> list[np.ndarray]:
    source = open_source(f"seq:{folder}")
    k = source.intrinsics
    assert (k.width, k.height) == (640, 480)
    assert (k.fx, k.fy, k.cx, k.cy) == (476.007, 476.007, 313.683, 242.755)
    assert source.depth_unit == pytest.approx(0.000125)
    frames = list(source)
    assert len(frames) == len(list(folder.glob("*.png")))
    numbers = [f.index for f in frames]
    assert numbers == sorted(numbers)  # natural order: 30 before 110
    valid_all = []
    for frame, path in zip(frames, source.files, strict=True):
        raw = _raw_png(path)
        np.testing.assert_allclose(frame.depth, raw * 0.000125, rtol=1e-6)
        valid = frame.depth[frame.valid()]
        assert 0.15 < valid.size / frame.depth.size < 0.3  # 21-23 % valid, give or take
        assert 0.6 < np.median(valid) < 0.85
        valid_all.append(valid)
    return valid_all


def _write(path, pixels: np.ndarray, fmt) -> None:
    h, w = pixels.shape
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), oiio.ImageSpec(w, h, 1, fmt))
    assert out.write_image(np.ascontiguousarray(pixels).reshape(h, w, 1))  # (H, W, C) for OIIO
    out.close()


def test_16bit_png_and_exr_sequences_round_trip(tmp_path):
    frames = list(SyntheticSource(frames=3, noise=0.001, holes=0.02, seed=4))
    png, exr = tmp_path / "png", tmp_path / "exr"
    png.mkdir()
    exr.mkdir()
    unit = 0.000125
    k = frames[0].intrinsics
    sidecar = {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "fps": 15}
    (png / "depth.json").write_text(json.dumps({**sidecar, "depth_unit": unit}))
    (exr / "depth.json").write_text(json.dumps(sidecar))
    for i, f in enumerate(frames):
        _write(png / f"{i * 10}.png", np.round(f.depth / unit).astype(np.uint16), oiio.UINT16)
        _write(exr / f"frame{i}.exr", f.depth, oiio.FLOAT)
    from_png = list(ImageSequenceSource(png))
    from_exr = list(ImageSequenceSource(exr))
    for f, a, b in zip(frames, from_png, from_exr, strict=True):
        np.testing.assert_allclose(a.depth, f.depth, atol=unit / 2 + 1e-7)
        np.testing.assert_array_equal(b.depth, f.depth)
        assert a.intrinsics == f.intrinsics
    assert [a.time for a in from_png] == pytest.approx([0.0, 10 / 15, 20 / 15])


def test_missing_sidecar_is_one_clear_error(tmp_path):
    _write(tmp_path / "0.png", np.zeros((4, 4), np.uint16), oiio.UINT16)
    with pytest.raises(CelHairError, match="depth.json") as err:
        ImageSequenceSource(tmp_path)
    assert "\n" not in str(err.value)
    result = run_cli("track", "--source", f"seq:{tmp_path}", "--layer", tmp_path / "t.usda")
    assert result.code == 2 and "depth.json" in result.err and not (tmp_path / "t.usda").exists()


def test_session_file_replays_frames_and_events_exactly(tmp_path):
    source = SyntheticSource(frames=4, noise=0.001, seed=2)
    events = [
        HidEvent(0.01, "05f3:00ff", bytes([1, 0])),
        HidEvent(0.09, "05f3:00ff", bytes([0, 0])),
        HidEvent(0.1, "05f3:00ff", b"", unplugged=True),
    ]
    paths = []
    for name in ("a.session.zip", "b.session.zip"):
        writer = SessionWriter(tmp_path / name, source.intrinsics, source.name)
        writer.add_device("05f3:00ff")
        stored = [writer.add_frame(frame) for frame in source]
        for e in events:
            writer.add_event(e)
        paths.append(writer.close())
    assert paths[0].read_bytes() == paths[1].read_bytes()  # deterministic files
    replay = SessionSource(paths[0])
    assert replay.events == events and replay.devices == ["05f3:00ff"]
    for original, a, b in zip(source, stored, replay, strict=True):
        np.testing.assert_array_equal(a.depth, b.depth)
        np.testing.assert_allclose(b.depth, original.depth, atol=0.0000625 + 1e-7)  # half a unit
        assert (a.time, a.index) == (b.time, b.index)
    assert not list(tmp_path.glob(".*tmp*"))


def test_bad_session_file_is_refused(tmp_path):
    bad = tmp_path / "x.session.zip"
    bad.write_text("not a zip")
    with pytest.raises(CelHairError, match="not a celhair session file"):
        SessionSource(bad)


def test_synthetic_source_is_deterministic():
    a = [f.depth for f in SyntheticSource(frames=3, noise=0.001, holes=0.01, seed=9)]
    b = [f.depth for f in SyntheticSource(frames=3, noise=0.001, holes=0.01, seed=9)]
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_realsense_missing_package_is_one_line(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)  # import fails as when not installed
    with pytest.raises(CelHairError, match="pyrealsense2 is not installed"):
        open_source("realsense")
    result = run_cli("track", "--source", "realsense", "--layer", tmp_path / "t.usda")
    assert result.code == 2
    assert result.err.count("\n") == 1 and "celhair[realsense]" in result.err


def test_unknown_source_is_refused(tmp_path):
    result = run_cli("track", "--source", "webcam", "--layer", tmp_path / "t.usda")
    assert result.code == 2 and "unknown depth source" in result.err
