"""``celhair track`` on hostile depth input, session files and unwritable outputs:
one line naming the file, exit status 2, nothing written."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import OpenImageIO as oiio
import pytest

from celhair.tracking.session_file import SessionWriter
from celhair.tracking.synthetic_source import SyntheticSource
from tests.conftest import run_cli

SIDECAR = {"depth_unit": 0.000125, "fx": 476.0, "fy": 476.0, "cx": 32.0, "cy": 24.0, "fps": 30}


def _write_frame(path, pixels: np.ndarray, fmt) -> None:
    h, w = pixels.shape
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), oiio.ImageSpec(w, h, 1, fmt))
    assert out.write_image(np.ascontiguousarray(pixels).reshape(h, w, 1))
    out.close()


def _refused(result, *words, layer=None):
    lines = [line for line in result.err.splitlines() if line.strip()]
    assert result.code == 2, (result.code, result.err)
    assert len(lines) == 1 and "Traceback" not in result.err, result.err
    for word in words:
        assert word in lines[0], lines[0]
    if layer is not None:
        assert not layer.exists()
    return lines[0]


def _sequence(folder, sidecar=SIDECAR, fmt=oiio.UINT16):
    folder.mkdir()
    (folder / "depth.json").write_text(json.dumps(sidecar) if isinstance(sidecar, dict) else sidecar)
    _write_frame(
        folder / "0.png",
        np.full(
            (48, 64), 4000 if fmt == oiio.UINT16 else 200, dtype=np.uint16 if fmt == oiio.UINT16 else np.uint8
        ),
        fmt,
    )
    return folder


def test_good_sequence_runs(tmp_path):
    result = run_cli(
        "track",
        "--no-preview",
        "--source",
        f"seq:{_sequence(tmp_path / 'seq')}",
        "--layer",
        tmp_path / "t.usda",
    )
    assert result.code == 0, result.err


def test_8bit_frames_are_refused(tmp_path):
    folder = _sequence(tmp_path / "seq", fmt=oiio.UINT8)
    layer = tmp_path / "t.usda"
    _refused(run_cli("track", "--source", f"seq:{folder}", "--layer", layer), "0.png", "uint8", layer=layer)


@pytest.mark.parametrize(
    "key, value",
    [
        ("depth_unit", 0),
        ("depth_unit", -0.001),
        ("depth_unit", 1e300),
        ("depth_unit", "0.1mm"),
        ("fx", -476.0),
        ("fy", 0),
        ("fps", 0),
        ("fps", -30),
        ("cx", None),
        ("cy", "centre"),
    ],
)
def test_bad_sidecar_values_are_refused(tmp_path, key, value):
    sidecar = {**SIDECAR, key: value}
    if value is None:
        del sidecar[key]
    folder = _sequence(tmp_path / "seq", sidecar)
    layer = tmp_path / "t.usda"
    _refused(run_cli("track", "--source", f"seq:{folder}", "--layer", layer), "depth.json", key, layer=layer)


@pytest.mark.parametrize("text", ["[1, 2]", '{"fx": NaN}', "{" * 100_000, "not json"])
def test_sidecar_of_the_wrong_shape_is_refused(tmp_path, text):
    folder = _sequence(tmp_path / "seq", text)
    layer = tmp_path / "t.usda"
    _refused(run_cli("track", "--source", f"seq:{folder}", "--layer", layer), "depth.json", layer=layer)


@pytest.fixture(scope="module")
def session_parts(tmp_path_factory):
    """The members of a real recorded session (3 synthetic frames, one event)."""
    from celhair.tracking.hid_events import HidEvent

    path = tmp_path_factory.mktemp("session") / "good.session.zip"
    source = SyntheticSource(frames=3, seed=2)
    writer = SessionWriter(path, source.intrinsics, source.name)
    for frame in source:
        writer.add_frame(frame)
    writer.add_event(HidEvent(0.05, "keyboard", b" "))
    writer.close()
    with zipfile.ZipFile(path) as z:
        return {name: z.read(name) for name in z.namelist()}


def _session(path, parts, meta_change=None, **replace):
    meta = json.loads(parts["session.json"])
    if meta_change is not None:
        meta = meta_change(meta)
    members = {**parts, "session.json": json.dumps(meta).encode(), **replace}
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            if data is not None:
                z.writestr(name, data)
    return path


def _npy(array, allow_pickle=False):
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, array, allow_pickle=allow_pickle)
    return buffer.getvalue()


def _set(key, value):
    def change(meta):
        meta[key] = value
        return meta

    return change


SESSION_CASES = {
    "session.json a list": dict(meta_change=lambda m: [m]),
    "no intrinsics": dict(meta_change=lambda m: {k: v for k, v in m.items() if k != "intrinsics"}),
    "frames a dict": dict(meta_change=_set("frames", {"0": 1})),
    "frame time a string": dict(meta_change=lambda m: {**m, "frames": [{"index": 0, "time": "soon"}]}),
    "event report not hex": dict(
        meta_change=lambda m: {**m, "events": [{"t": 0, "device": "keyboard", "report": "zz"}]}
    ),
    "event t missing": dict(meta_change=lambda m: {**m, "events": [{"device": "keyboard", "report": "20"}]}),
    "event a number": dict(meta_change=_set("events", [3])),
    "negative intrinsics": dict(meta_change=lambda m: {**m, "intrinsics": {**m["intrinsics"], "fx": -1}}),
    "depth_unit 1e300": dict(meta_change=_set("depth_unit", 1e300)),
    "missing frame": {"frames/000001.npy": None},
    "3-D frame": {"frames/000000.npy": _npy(np.zeros((2, 48, 64), np.uint16))},
    "pickled frame": {"frames/000000.npy": _npy(np.array([{"a": 1}], dtype=object), allow_pickle=True)},
    "zip bomb frame": {"frames/000000.npy": b"\0" * (64 << 20)},
    "no session.json": {"session.json": None},
}


@pytest.mark.parametrize("case", sorted(SESSION_CASES))
def test_hostile_session_files_are_refused(tmp_path, session_parts, case):
    spec = dict(SESSION_CASES[case])
    change = spec.pop("meta_change", None)
    path = _session(tmp_path / "s.session.zip", session_parts, change, **spec)
    before = path.read_bytes()
    layer = tmp_path / "t.usda"
    _refused(
        run_cli("track", "--no-preview", "--source", f"session:{path}", "--layer", layer),
        str(path),
        layer=layer,
    )
    assert path.read_bytes() == before


def test_the_unmutated_session_replays(tmp_path, session_parts):
    path = _session(tmp_path / "s.session.zip", session_parts)
    result = run_cli("track", "--no-preview", "--source", f"session:{path}", "--layer", tmp_path / "t.usda")
    assert result.code == 0, result.err


def test_unwritable_layer_and_preview_locations_are_refused(tmp_path):
    afile = tmp_path / "a-file"
    afile.write_text("x")
    for layer in (afile / "tracked.usda", tmp_path / "proc" / "x.usda"):
        if "proc" in str(layer):
            layer = __import__("pathlib").Path("/proc/self/tracked.usda")
        _refused(run_cli("track", "--source", "synthetic", "--layer", layer), str(layer.parent))
    folder = tmp_path / "a-folder.usda"
    folder.mkdir()
    _refused(run_cli("track", "--source", "synthetic", "--no-preview", "--layer", folder), "a-folder.usda")
    layer = tmp_path / "t.usda"
    _refused(
        run_cli("track", "--source", "synthetic", "--layer", layer, "--preview", afile / "previews"), "a-file"
    )
    _refused(
        run_cli(
            "track", "--source", "synthetic", "--no-preview", "--layer", layer, "--record", afile / "x.zip"
        ),
        "a-file",
    )
    assert not layer.exists()
