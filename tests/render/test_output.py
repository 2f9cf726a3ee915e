"""Files a render writes: the EXR's channels, formats and metadata read back with
OpenImageIO, the PNG's colours through OpenColorIO, frame ranges."""

from __future__ import annotations

import json

import numpy as np
import OpenImageIO as oiio
from pxr import Gf, Usd, UsdGeom

from celhair.render.colour import ColourPipeline
from celhair.render.toon import ToonMaterial
from tests.conftest import run_cli
from tests.render.stages import straight, write_stage

EXPECTED_CHANNELS = {
    "R",
    "G",
    "B",
    "A",
    "I_specular",
    "I_diffuse",
    "I_latitude",
    "I_longitude",
    "N.X",
    "N.Y",
    "N.Z",
    "P.X",
    "P.Y",
    "P.Z",
    "Z",
    "id",
    "outline",
}


def test_exr_channels_formats_and_metadata(examples_dir, tmp_path):
    out = tmp_path / "beauty.####.exr"
    result = run_cli(
        "render", examples_dir / "side-tail" / "shot.usda", "-o", out, "--frames", "5", "--res", "96x54", "-q"
    )
    assert result.code == 0, result.err
    buf = oiio.ImageBuf(str(tmp_path / "beauty.0005.exr"))
    spec = buf.spec()
    assert (spec.width, spec.height) == (96, 54)
    assert set(spec.channelnames) == EXPECTED_CHANNELS
    formats = dict(zip(spec.channelnames, (str(f) for f in spec.channelformats), strict=True))
    assert formats["R"] == formats["A"] == formats["N.X"] == formats["I_specular"] == "half"
    assert formats["id"] == formats["Z"] == formats["P.X"] == "float"
    assert spec.getattribute("celhair:camera") == "/Cameras/Main"
    assert spec.getattribute("celhair:frame") == 5.0
    assert spec.getattribute("celhair:mode") == "lipschitz"
    assert spec.getattribute("celhair:resolution") == "96x54"
    assert spec.getattribute("celhair:renderSettings") == "/Render/Settings"
    assert spec.getattribute("celhair:version")
    ids = json.loads(spec.getattribute("celhair:ids"))
    assert ids[0] == [1, 48, "/Character/Head/Hair/SideTail"]
    materials = json.loads(spec.getattribute("celhair:materials"))
    assert materials[0]["path"] == "/Character/Looks/HairToon"

    px = buf.get_pixels(oiio.FLOAT)
    ch = {name: px[..., i] for i, name in enumerate(spec.channelnames)}
    covered = ch["A"] > 0.999
    assert covered.sum() > 100
    n = np.stack([ch["N.X"], ch["N.Y"], ch["N.Z"]], -1)[covered]
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=3e-3)  # half precision
    # Z is the camera-space depth of P.
    to_camera = np.array(spec.getattribute("worldToCamera"), dtype=np.float64).reshape(4, 4)
    p = np.stack([ch["P.X"], ch["P.Y"], ch["P.Z"]], -1)[covered]
    cam = np.c_[p, np.ones(len(p))] @ to_camera
    np.testing.assert_allclose(-cam[:, 2], ch["Z"][covered], rtol=1e-4)
    assert np.all(np.isinf(ch["Z"][ch["A"] == 0]))
    hair_ids = ch["id"][covered]
    assert set(np.unique(hair_ids)) <= set(range(1, 50))
    assert (hair_ids <= 48).any() and (hair_ids == 49).any()  # hair and the head sphere


def test_png_returns_a_flat_authored_colour(tmp_path):
    flat = (0.8, 0.4, 0.2)
    material = ToonMaterial(t_specular=2.0, c_specular=(0, 0, 0), c_diffuse=flat, c_shade=flat, outline=False)
    stage = write_stage(
        tmp_path / "flat.usda", [straight(0.0, 0.03, 1.0)], 0.35, resolution=(64, 64), material=material
    )
    result = run_cli("render", stage, "-o", tmp_path / "flat.exr", "--frames", "1", "--png", "-q")
    assert result.code == 0, result.err
    png = oiio.ImageBuf(str(tmp_path / "flat.png"))
    assert png.spec().format == oiio.UINT8
    px = png.get_pixels(oiio.UINT8).astype(np.int64)
    inside = px[..., 3] == 255
    assert inside.sum() > 200
    want = np.broadcast_to(np.round(255 * np.array(flat)), (inside.sum(), 3))
    np.testing.assert_allclose(px[inside][:, :3], want, atol=1)
    assert (px[..., 3] == 0).sum() > 1000  # the background is transparent
    # The EXR holds the scene-linear value of the config.
    exr = oiio.ImageBuf(str(tmp_path / "flat.exr")).get_pixels(oiio.FLOAT)
    linear = ColourPipeline().to_linear(np.array(flat, np.float32))
    np.testing.assert_allclose(exr[inside][:, :3], np.broadcast_to(linear, (inside.sum(), 3)), rtol=2e-3)


def test_frame_range_skips_overwrites_and_goes_on_after_a_failure(tmp_path):
    stage_path = write_stage(tmp_path / "tube.usda", [straight(0.0, 0.02, 1.0)], 0.35, resolution=(32, 32))
    stage = Usd.Stage.Open(str(stage_path))
    clip = UsdGeom.Camera(stage.GetPrimAtPath("/World/Camera")).GetClippingRangeAttr()
    for frame in (1, 3):
        clip.Set(Gf.Vec2f(0.1, 10.0), frame)
    clip.Set(Gf.Vec2f(5.0, 1.0), 2)  # near > far at frame 2: that frame fails
    stage.Save()
    out = tmp_path / "r" / "b.##.exr"
    first = run_cli("render", stage_path, "-o", out, "--frames", "1-3", "-q")
    assert first.code == 1
    assert "frame 2 failed" in first.err and "clippingRange" in first.err
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == [
        "b.01.exr",
        "b.03.exr",
    ]  # no temp files left
    stamp = (tmp_path / "r" / "b.01.exr").stat().st_mtime_ns
    again = run_cli("render", stage_path, "-o", out, "--frames", "1", "-q")
    assert again.code == 0 and "skipped 1 frame" in again.out
    assert (tmp_path / "r" / "b.01.exr").stat().st_mtime_ns == stamp
    forced = run_cli("render", stage_path, "-o", out, "--frames", "1", "--overwrite", "-q")
    assert forced.code == 0 and "wrote" in forced.out
    assert (tmp_path / "r" / "b.01.exr").stat().st_mtime_ns != stamp
