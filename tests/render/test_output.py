"""Files a render writes: the EXR's channels, formats and metadata read back with
OpenImageIO, the PNG's colours through OpenColorIO, frame ranges."""

from __future__ import annotations

import json

import numpy as np
import OpenImageIO as oiio
from pxr import Gf, Usd, UsdGeom

from celhair.render import cryptomatte
from celhair.render.colour import ColourPipeline
from celhair.render.image import EMPTY_DEPTH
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
    *(
        f"{layer}{group}.{c}"
        for layer in ("CryptoObject", "CryptoMaterial")
        for group in ("00", "01")
        for c in "RGBA"
    ),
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
    # Empty pixels have a large finite depth, so differences of Z stay finite.
    assert np.isfinite(ch["Z"]).all()
    assert (ch["Z"][ch["A"] == 0] == EMPTY_DEPTH).all() and (ch["Z"][covered] < 10.0).all()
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


def test_display_transform_in_slices_equals_one_ocio_call():
    # A buffer past PARALLEL_PIXELS goes through OCIO in slices on threads: the same
    # values as one call over it, for even and uneven slice counts.
    from celhair.render.colour import PARALLEL_PIXELS

    colour = ColourPipeline()
    rng = np.random.default_rng(5)
    rgb = rng.uniform(-0.1, 4.0, (PARALLEL_PIXELS // 250 + 7, 251, 3)).astype(np.float32)
    whole = rgb.copy()
    colour._to_display.applyRGB(whole)
    assert not np.array_equal(whole, rgb)
    for threads in (2, 3):
        sliced = colour.to_display_in_place(rgb.copy(), threads)
        assert np.array_equal(sliced, whole)


def test_render_frame_builds_one_colour_pipeline_per_config(tmp_path, monkeypatch):
    # render_frame with no pipeline passed takes the process's one for the config
    # $OCIO names at the call, instead of building OCIO processors every frame.
    from celhair.fileio import open_stage
    from celhair.render import colour
    from celhair.render.renderer import RenderOptions, render_frame
    from celhair.render.scene import read_scene

    built = []
    init = colour.ColourPipeline.__init__

    def counted(self, name=None):
        built.append(name)
        init(self, name)

    monkeypatch.setattr(colour.ColourPipeline, "__init__", counted)
    colour._shared.cache_clear()
    monkeypatch.delenv("OCIO", raising=False)
    stage = write_stage(tmp_path / "s.usda", [straight(0.0, 0.03, 1.0)], 0.35, resolution=(32, 32))
    scene = read_scene(open_stage(stage), 1.0, file=str(stage))
    first = render_frame(scene, RenderOptions(outlines=False)).beauty
    again = render_frame(scene, RenderOptions(outlines=False)).beauty
    assert built == [colour.DEFAULT_CONFIG]
    assert np.array_equal(first, again) and (first[..., 3] > 0).any()
    monkeypatch.setenv("OCIO", "ocio://cg-config-latest")
    assert colour.shared_pipeline().name == "ocio://cg-config-latest"
    assert colour.shared_pipeline() is colour.shared_pipeline()
    assert colour.shared_pipeline() is not colour.shared_pipeline(colour.DEFAULT_CONFIG)
    assert built == [colour.DEFAULT_CONFIG, "ocio://cg-config-latest"]
    colour._shared.cache_clear()  # later tests build theirs with the real class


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


def test_exr_names_its_colour_space_with_chromaticities(examples_dir, tmp_path):
    out = tmp_path / "beauty.####.exr"
    result = run_cli(
        "render", examples_dir / "side-tail" / "shot.usda", "-o", out, "--frames", "5", "--res", "32x18", "-q"
    )
    assert result.code == 0, result.err
    spec = oiio.ImageInput.open(str(tmp_path / "beauty.0005.exr")).spec()
    linear = ColourPipeline().linear
    assert linear == "ACEScg"  # the studio config's scene_linear
    # OIIO stores its canonical name of the space (lin_ap1_scene for ACEScg).
    assert oiio.ColorConfig().equivalent(spec.getattribute("oiio:ColorSpace"), linear)
    # ACEScg = AP1 primaries, ACES white (S-2014-004).
    ap1 = (0.713, 0.293, 0.165, 0.830, 0.128, 0.044, 0.32168, 0.33767)
    np.testing.assert_allclose(spec.getattribute("chromaticities"), ap1, atol=2e-3)


def test_murmur3_matches_the_reference_vectors():
    assert cryptomatte.murmur3_32(b"") == 0
    assert cryptomatte.murmur3_32(b"hello") == 0x248BFA47
    assert cryptomatte.murmur3_32(b"The quick brown fox jumps over the lazy dog") == 0x2E4FF723
    # Cryptomatte ids never have exponent 0 or 255 (no denormals, inf or NaN).
    for name in ("/Character/Head/Hair/SideTail", "/Character/Head/Skull", "a", "bunny"):
        value = cryptomatte.hash_as_float(cryptomatte.name_hash(name))
        assert np.isfinite(value) and (value == 0 or abs(value) >= np.finfo(np.float32).tiny)


def test_cryptomatte_decodes_to_prim_names_whose_coverage_sums_to_alpha(examples_dir, tmp_path):
    out = tmp_path / "beauty.####.exr"
    stage = examples_dir / "side-tail" / "shot.usda"
    result = run_cli("render", stage, "-o", out, "--frames", "13", "--res", "96x54", "--spp", "4", "-q")
    assert result.code == 0, result.err
    buf = oiio.ImageBuf(str(tmp_path / "beauty.0013.exr"))
    spec = buf.spec()
    px = buf.get_pixels(oiio.FLOAT)
    channels = list(spec.channelnames)
    alpha = px[..., channels.index("A")]
    for layer, expected in (
        ("CryptoObject", {"/Character/Head/Hair/SideTail", "/Character/Head/Skull"}),
        ("CryptoMaterial", {"/Character/Looks/HairToon", "/Character/Head/Skull"}),
    ):
        key = f"cryptomatte/{cryptomatte.layer_key(layer)}"
        assert spec.getattribute(f"{key}/name") == layer
        assert spec.getattribute(f"{key}/hash") == "MurmurHash3_32"
        assert spec.getattribute(f"{key}/conversion") == "uint32_to_float32"
        header = {f"{key}/manifest": spec.getattribute(f"{key}/manifest")}
        manifest = json.loads(header[f"{key}/manifest"])
        assert set(manifest) == expected
        for name, value in manifest.items():
            assert int(value, 16) == cryptomatte.name_hash(name)
        mattes = cryptomatte.decode(channels, px, header, layer)
        total = sum(mattes.values())
        # Coverages sum to alpha (half precision), outlines included.
        np.testing.assert_allclose(total, alpha, atol=2e-3)
        assert all(m.max() > 0.99 for m in mattes.values())
        # At least two ranks carry coverage (where hair meets the head), highest first.
        rank0 = px[..., channels.index(f"{layer}00.G")]
        rank1 = px[..., channels.index(f"{layer}00.A")]
        assert (rank0 > 0).sum() > 20 and (rank1 > 0).sum() > 0
        assert (rank0 >= rank1).all()
        if layer == "CryptoObject":
            # The hair matte lies where the pixel-centre id is a hair curve.
            hair = mattes["/Character/Head/Hair/SideTail"]
            ids = px[..., channels.index("id")]
            assert (hair[(ids >= 1) & (ids <= 48) & (alpha > 0.999)] > 0.5).mean() > 0.95
