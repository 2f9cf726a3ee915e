"""``celhair track`` end to end on real stages: layers left alone, replays, --undo,
the real SR305 sequence, the calibration prim."""

from __future__ import annotations

import shutil

import numpy as np
import OpenImageIO as oiio
from pxr import Gf, Sdf, Usd, UsdGeom

from celhair.fileio import open_stage
from celhair.schemas.skeleton import read_skeletons
from tests.conftest import assert_stage_valid, run_cli


def _track(*args):
    result = run_cli("track", "--no-preview", *args)
    assert result.code == 0, result.err
    return result


def _tracked_curves(shot):
    return [sk for sk in read_skeletons(open_stage(shot)) if "/Tracked/" in sk.path]


def test_tracking_leaves_other_layers_alone(example_copy):
    folder = example_copy("side-tail")
    shot, groom, layer = folder / "shot.usda", folder / "groom.usda", folder / "tracked.usda"
    groom_before, shot_before = groom.read_bytes(), shot.read_bytes()
    _track("--source", "synthetic", "--stage", shot, "--layer", layer)
    assert groom.read_bytes() == groom_before
    # the shot's root layer differs only by the new sublayer entry
    after = Sdf.Layer.OpenAsAnonymous(str(shot))
    assert list(after.subLayerPaths)[0] == "./tracked.usda"
    after.subLayerPaths.remove("./tracked.usda")
    before = Sdf.Layer.OpenAsAnonymous(str(shot))
    before.ImportFromString(shot_before.decode())
    assert after.ExportToString() == before.ExportToString()
    changed = [
        line for line in shot.read_text().splitlines() if line not in shot_before.decode().splitlines()
    ]
    assert all(
        "tracked.usda" in line or "subLayers" in line or line.strip() in ("", "]") or ".usda@" in line
        for line in changed
    ), changed
    assert_stage_valid(shot)
    assert_stage_valid(layer)
    curves = _tracked_curves(shot)
    assert len(curves) == 1 and curves[0].path == "/Character/Head/Hair/Tracked/Stroke_0001"
    sk = curves[0]
    # the script narrows the fingers from 4 cm to 2 cm apart: radius 2 cm -> 1 cm
    assert 0.009 < sk.radius.min() and sk.radius.max() < 0.021 and sk.radius[0] > sk.radius[-1]
    steps = np.linalg.norm(np.diff(sk.points, axis=0), axis=1)
    assert steps.min() >= 0.01 - 1e-6 and sk.node_count >= 10
    # the default calibration puts the working point at the parent's origin (the hair)
    assert np.abs(sk.points).max() < 0.25
    # a second run adds a stroke and does not touch the shot again
    shot_once = shot.read_bytes()
    _track("--source", "synthetic", "--stage", shot, "--layer", layer)
    assert shot.read_bytes() == shot_once
    assert [c.path.rsplit("/", 1)[1] for c in _tracked_curves(shot)] == ["Stroke_0001", "Stroke_0002"]


def test_no_sublayer_leaves_the_shot_byte_identical(example_copy):
    folder = example_copy("split-merge")
    shot = folder / "shot.usda"
    before = shot.read_bytes()
    _track("--source", "synthetic", "--stage", shot, "--layer", folder / "tracked.usda", "--no-sublayer")
    assert shot.read_bytes() == before and (folder / "tracked.usda").is_file()


def test_replayed_session_gives_the_same_curves_twice(examples_dir, tmp_path, pedal_session):
    layers = []
    for k in range(2):
        folder = tmp_path / f"run{k}"
        shutil.copytree(examples_dir / "side-tail", folder)
        layer = folder / "tracked.usda"
        result = _track(
            "--source", f"session:{pedal_session}", "--stage", folder / "shot.usda", "--layer", layer
        )
        assert "wrote 2 strokes" in result.out
        layers.append((layer, _tracked_curves(folder / "shot.usda")))
    (a, curves_a), (b, curves_b) = layers
    assert a.read_bytes() == b.read_bytes()
    assert len(curves_a) == 2
    for x, y in zip(curves_a, curves_b, strict=True):
        np.testing.assert_array_equal(x.points, y.points)
        np.testing.assert_array_equal(x.radius, y.radius)
    # pedal held 0.4-1.2 s and 1.6-2.5 s: the second stroke is the longer one
    assert curves_a[1].node_count > curves_a[0].node_count >= 3


def test_replay_with_new_thresholds_and_recording(tmp_path, pedal_session):
    base = _track("--source", f"session:{pedal_session}", "--layer", tmp_path / "a.usda")
    other = _track(
        "--source", f"session:{pedal_session}", "--layer", tmp_path / "b.usda", "--spacing", "0.02"
    )
    assert "wrote 2 strokes" in base.out and "wrote 2 strokes" in other.out
    a = Usd.Stage.Open(str(tmp_path / "a.usda"))
    b = Usd.Stage.Open(str(tmp_path / "b.usda"))
    na = len(a.GetPrimAtPath("/Tracked/Stroke_0002").GetAttribute("points").Get())
    nb = len(b.GetPrimAtPath("/Tracked/Stroke_0002").GetAttribute("points").Get())
    assert nb < na
    # a headless synthetic run recorded, then replayed, gives the same layer
    _track(
        "--source", "synthetic", "--layer", tmp_path / "live.usda", "--record", tmp_path / "rec.session.zip"
    )
    _track("--source", f"session:{tmp_path / 'rec.session.zip'}", "--layer", tmp_path / "replay.usda")
    assert (tmp_path / "live.usda").read_bytes() == (tmp_path / "replay.usda").read_bytes()


def test_undo_restores_the_layer(example_copy, pedal_session):
    folder = example_copy("side-tail")
    shot, layer = folder / "shot.usda", folder / "tracked.usda"
    _track("--source", "synthetic", "--stage", shot, "--layer", layer)
    once, shot_once = layer.read_bytes(), shot.read_bytes()
    _track("--source", "synthetic", "--stage", shot, "--layer", layer)
    assert layer.read_bytes() != once
    result = run_cli("track", "--undo", "--stage", shot, "--layer", layer)
    assert result.code == 0 and "Stroke_0002" in result.out
    assert layer.read_bytes() == once and shot.read_bytes() == shot_once
    assert run_cli("track", "--undo", "--stage", shot, "--layer", layer).code == 0
    empty = run_cli("track", "--undo", "--stage", shot, "--layer", layer)
    assert empty.code == 2 and "no stroke to undo" in empty.err


def test_real_sequence_headless_writes_previews_and_a_valid_layer(shared_data, tmp_path):
    seq = shared_data / "hand-depth-sr305" / "20210326-230536"
    layer = tmp_path / "tracked.usda"
    result = run_cli("track", "--source", f"seq:{seq}", "--layer", layer)
    assert result.code == 0, result.err
    assert_stage_valid(layer)
    previews = sorted((tmp_path / "tracked_preview").glob("frame_*.png"))
    assert [p.name for p in previews][:2] == ["frame_000030.png", "frame_000050.png"] and len(previews) == 8
    image = oiio.ImageInput.open(str(previews[0]))
    spec = image.spec()
    pixels = image.read_image(0, 0, 0, 3, "uint8")
    image.close()
    assert (spec.width, spec.height, spec.nchannels) == (640, 480, 3)
    red = (pixels[..., 0] > 200) & (pixels[..., 1] < 150)
    green = (pixels[..., 1] > 200) & (pixels[..., 0] < 100)
    assert red.sum() > 20 and green.sum() >= 10  # a fingertip region and the tip crosses
    stage = Usd.Stage.Open(str(layer))
    assert stage.GetPrimAtPath("/Tracked/Stroke_0001").IsValid()


def test_tracking_space_prim_moves_the_strokes(tmp_path, pedal_session):
    _track("--source", f"session:{pedal_session}", "--layer", tmp_path / "plain.usda")
    # a shot whose TrackingSpace is the default calibration moved by 10 m in x
    shot = Sdf.Layer.CreateNew(str(tmp_path / "shot.usda"))
    shot.pseudoRoot.SetInfo(UsdGeom.Tokens.upAxis, UsdGeom.Tokens.z)
    shot.pseudoRoot.SetInfo(UsdGeom.Tokens.metersPerUnit, 1.0)
    shot.defaultPrim = "World"
    shot.Save()
    stage = Usd.Stage.Open(shot)
    UsdGeom.Xform.Define(stage, "/World")
    space = UsdGeom.Xform.Define(stage, "/World/TrackingSpace")
    m = Gf.Matrix4d(1, 0, 0, 0, 0, 0, -1, 0, 0, 1, 0, 0, 10.0, -0.7, 0, 1)
    space.AddTransformOp().Set(m)
    stage.GetRootLayer().Save()
    _track(
        "--source",
        f"session:{pedal_session}",
        "--stage",
        tmp_path / "shot.usda",
        "--layer",
        tmp_path / "moved.usda",
        "--parent",
        "/World/Tracked",
    )
    plain, moved = Usd.Stage.Open(str(tmp_path / "plain.usda")), open_stage(tmp_path / "shot.usda")
    a = np.array(plain.GetPrimAtPath("/Tracked/Stroke_0001").GetAttribute("points").Get())
    b = np.array(moved.GetPrimAtPath("/World/Tracked/Stroke_0001").GetAttribute("points").Get())
    np.testing.assert_allclose(b - a, np.tile([10.0, 0, 0], (len(a), 1)), atol=1e-5)
    assert_stage_valid(tmp_path / "shot.usda")


def test_calibration_json_and_bad_values(tmp_path, pedal_session):
    import json

    calib = tmp_path / "calib.json"
    calib.write_text(json.dumps({"matrix": (np.eye(4) * [2, 2, 2, 1]).tolist()}))
    _track("--source", f"session:{pedal_session}", "--layer", tmp_path / "c.usda", "--calibration", calib)
    stage = Usd.Stage.Open(str(tmp_path / "c.usda"))
    r = stage.GetPrimAtPath("/Tracked/Stroke_0001").GetAttribute("primvars:celhair:radius").Get()
    assert 0.018 < min(r) and max(r) < 0.042  # fingers 2-4 cm apart, scaled 2x
    bad = tmp_path / "bad.json"
    bad.write_text('{"matrix": [[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1]]}')
    res = run_cli("track", "--source", "synthetic", "--layer", tmp_path / "d.usda", "--calibration", bad)
    assert res.code == 2 and "singular" in res.err and not (tmp_path / "d.usda").exists()
    res = run_cli("track", "--source", "synthetic", "--layer", tmp_path / "e.usda", "--threshold", "-1")
    assert res.code == 2 and "threshold" in res.err
