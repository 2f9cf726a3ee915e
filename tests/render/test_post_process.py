"""The finishing passes in C++ (render/cpp/post_process.cpp: outlines, thin-tip
edges, shade clean-up, the outline fold into the Cryptomatte slots) equal their
numpy formulation (tests/render/post_oracle.py) bit for bit on real renders, and
run with the GIL released."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from celhair.examples import write_example
from celhair.fileio import open_stage
from celhair.render.colour import ColourPipeline
from celhair.render.cryptomatte import fold_outlines
from celhair.render.image import display_pixels, display_rgba8
from celhair.render.outlines import apply_outlines
from celhair.render.renderer import RenderOptions, core_materials, id_materials, object_ids, render_frame
from celhair.render.scene import read_scene
from celhair.render.shade_regions import clean_shade_regions, lit_classes
from tests.render import post_oracle

RAW = dict(outlines=False, clean_shade=False)


@pytest.fixture(scope="module")
def examples(tmp_path_factory):
    root = tmp_path_factory.mktemp("post")
    for name in ("side-tail", "character"):
        write_example(name, root / name)
    return root


def _raw_frame(examples, name: str, frame: float, resolution, spp: int):
    scene = read_scene(open_stage(examples / name / "shot.usda"), frame, file=name, resolution=resolution)
    return scene, render_frame(scene, RenderOptions(spp=spp, **RAW))


def _settings(scene):
    colour = ColourPipeline()
    return [
        (m.outline, m.outline_width, colour.to_linear(np.array(m.outline_color, np.float32)))
        for m in scene.materials
    ]


CASES = [
    ("side-tail", 1.0, (320, 180), 1),
    ("side-tail", 1.0, (320, 180), 4),  # thin tips from the sample coverage
    ("character", 13.0, (480, 270), 4),  # several materials, the head mesh
]


@pytest.mark.parametrize(("name", "time_code", "resolution", "spp"), CASES)
def test_outlines_and_fold_equal_the_numpy_formulation(examples, name, time_code, resolution, spp):
    scene, frame = _raw_frame(examples, name, time_code, resolution, spp)
    settings, obj = _settings(scene), object_ids(scene, frame.ids)
    pixel_angle = 2.0 * scene.camera.tan_x / scene.width
    origin = np.asarray(scene.camera.origin, dtype=np.float32)
    thin = spp > 1
    expected = frame.beauty.copy()
    want_cover, want_owner = post_oracle.apply_outlines(
        expected,
        frame.depth,
        frame.normal,
        obj,
        frame.material,
        settings,
        ids=frame.ids,
        position=frame.position,
        pixel_angle=pixel_angle,
        camera_origin=origin,
        thin_ids=post_oracle.uncentred_ids(frame.ids, frame.coverage_ids, frame.coverage) if thin else None,
        id_material=id_materials(scene),
    )
    got = frame.beauty.copy()
    cover, owner = apply_outlines(
        got,
        frame.depth,
        frame.normal,
        frame.position,
        frame.ids,
        obj,
        frame.material,
        settings,
        pixel_angle=pixel_angle,
        camera_origin=origin,
        coverage_ids=frame.coverage_ids if thin else None,
        coverage=frame.coverage if thin else None,
        id_material=id_materials(scene) if thin else None,
    )
    assert (want_cover > 0).sum() > 100  # there are lines to get wrong
    assert np.array_equal(cover, want_cover)
    assert np.array_equal(owner, want_owner)
    assert np.array_equal(got, expected)
    if thin:
        thin_ids = post_oracle.uncentred_ids(frame.ids, frame.coverage_ids, frame.coverage)
        assert (thin_ids > 0).any()  # the thin-tip rule has pixels to act on

    want_ids, want_slots = frame.coverage_ids.copy(), frame.coverage.copy()
    post_oracle.fold_outlines(want_ids, want_slots, want_cover, want_owner)
    ids, slots = frame.coverage_ids.copy(), frame.coverage.copy()
    fold_outlines(ids, slots, cover, owner)
    assert not np.array_equal(want_slots, frame.coverage)
    assert np.array_equal(ids, want_ids)
    assert np.array_equal(slots, want_slots)


@pytest.mark.parametrize(("name", "time_code", "resolution", "spp"), CASES[::2])
def test_shade_clean_up_equals_the_numpy_formulation(examples, name, time_code, resolution, spp):
    scene, frame = _raw_frame(examples, name, time_code, resolution, spp)
    materials = core_materials(scene, ColourPipeline())
    expected = frame.beauty.copy()
    want_lit = post_oracle.clean_shade_regions(expected, frame.intensity, frame.material, materials)
    got = frame.beauty.copy()
    lit = clean_shade_regions(got, frame.intensity, frame.material, materials)
    assert lit.dtype == bool
    assert np.array_equal(lit, want_lit)
    assert np.array_equal(got, expected)
    if name == "character":
        assert not np.array_equal(expected, frame.beauty)  # specks were recoloured


def test_outlines_of_materials_of_other_widths_equal_the_numpy_formulation():
    """Lines of three widths (one material's disabled) drawn from one list of taps
    equal each material's own offsets in the numpy formulation, on every thread count;
    so do the thin-tip edges with an id whose material is not one of the frame's."""
    rng = np.random.default_rng(7)
    h, w = 96, 131
    depth = np.where(rng.random((h, w)) < 0.15, np.inf, 1.0 + rng.random((h, w))).astype(np.float32)
    depth[:, : w // 5] = 2.0 + 0.001 * np.arange(w // 5, dtype=np.float32)  # smooth: no depth jumps
    normal = rng.normal(size=(h, w, 3)).astype(np.float32)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    position = rng.normal(size=(h, w, 3)).astype(np.float32)
    ids = np.where(np.isfinite(depth), rng.integers(1, 9, (h, w)), 0).astype(np.uint32)
    obj = np.where(ids == 0, -1, (ids > 4).astype(np.int64))
    material = np.where(ids == 0, -1, ids % 4).astype(np.int32)
    settings = [
        (True, 1.0, np.array([0.1, 0.2, 0.3], np.float32)),
        (True, 2.5, np.array([0.4, 0.5, 0.6], np.float32)),
        (False, 3.0, np.array([0.7, 0.8, 0.9], np.float32)),
        (True, 4.0, np.array([0.2, 0.9, 0.1], np.float32)),
    ]
    slots = 4
    coverage_ids = rng.integers(0, 12, (h, w, slots)).astype(np.uint32)
    coverage = (rng.random((h, w, slots)) * 0.3).astype(np.float32)
    id_material = np.array([-1, 0, 1, 2, 3, 0, 1, 2, 3, 7, 1, 0], np.int64)  # id 9: no such material
    beauty = rng.random((h, w, 4)).astype(np.float32)
    origin = np.zeros(3, np.float32)
    expected = beauty.copy()
    want_cover, want_owner = post_oracle.apply_outlines(
        expected,
        depth,
        normal,
        obj,
        material,
        settings,
        ids=ids,
        position=position,
        pixel_angle=0.01,
        camera_origin=origin,
        thin_ids=post_oracle.uncentred_ids(ids, coverage_ids, coverage),
        id_material=id_material,
    )
    assert len(np.unique(want_cover)) > 4  # the widths' coverages, and their overlaps
    for threads in (1, 3):
        got = beauty.copy()
        cover, owner = apply_outlines(
            got,
            depth,
            normal,
            position,
            ids,
            obj,
            material,
            settings,
            pixel_angle=0.01,
            camera_origin=origin,
            coverage_ids=coverage_ids,
            coverage=coverage,
            id_material=id_material,
            threads=threads,
        )
        assert np.array_equal(cover, want_cover), threads
        assert np.array_equal(owner, want_owner), threads
        assert np.array_equal(got, expected), threads


def _seam_crossing_classes(height: int, width: int, seed: int):
    """A synthetic frame whose lit / shade regions cross row-band seams at every
    scale: a two-armed spiral (two long regions winding through every band), vertical
    bars 3 to 40 rows tall (pieces below MIN_REGION in each band, some whole regions
    above it), U shapes joined only a band below, percolating noise, two materials
    and empty pixels. Returns beauty, intensity, material and the ToonMaterials."""
    from celhair._core import render as core

    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:height, 0:width].astype(np.float32)
    cy, cx = height / 2.0, width / 2.0
    angle = np.arctan2(y - cy, x - cx)
    radius = np.hypot(y - cy, x - cx)
    lit = np.sin(angle * 2.0 + radius * 0.35) > 0.0  # the spiral's two arms
    noise = slice(0, height // 4), slice(0, width // 3)
    lit[noise] = rng.random(lit[noise].shape) < 0.45
    bars = slice(height // 4, height), slice(0, width // 3)
    lit[bars] = False
    sub = lit[bars]
    for _ in range(60):
        length, column = int(rng.integers(3, 41)), int(rng.integers(0, sub.shape[1]))
        top = int(rng.integers(0, sub.shape[0] - length))
        sub[top : top + length, column] = True
    for column in range(2, sub.shape[1] - 4, 6):  # U: two arms of 9 rows, joined at their feet
        top = int(rng.integers(0, sub.shape[0] - 10))
        sub[top : top + 9, column] = True
        sub[top : top + 9, column + 2] = True
        sub[top + 9, column : column + 3] = True
    material = np.zeros((height, width), np.int32)
    material[:, width // 2 :] = 1
    material[rng.random((height, width)) < 0.002] = -1  # specks of empty pixels
    material[: height // 10, width // 2 : width // 2 + width // 5] = -1
    intensity = rng.random((height, width, 4)).astype(np.float32)
    intensity[..., 1] = np.where(lit, 0.9, 0.1)
    beauty = rng.random((height, width, 4)).astype(np.float32)
    materials = [
        core.ToonMaterial(
            t_specular=0.7,
            t_diffuse=0.5,
            c_specular=(0.3, 0.3, 0.2),
            c_diffuse=(0.8, 0.5, 0.4),
            c_shade=(0.3, 0.1, 0.2),
        ),
        core.ToonMaterial(
            t_specular=0.5,
            t_diffuse=0.5,
            c_specular=(0.1, 0.2, 0.3),
            c_diffuse=(0.2, 0.6, 0.9),
            c_shade=(0.1, 0.2, 0.4),
        ),
    ]
    return beauty, intensity, material, materials


@pytest.mark.parametrize("seed", [0, 1])
def test_shade_clean_up_across_band_seams_equals_one_thread(seed):
    """The clean-up labels regions in row bands, one set per thread count, and joins
    them at the seams: on regions crossing many seams, every thread count gives the
    one-thread frame and the numpy formulation's, bit for bit."""
    beauty, intensity, material, materials = _seam_crossing_classes(203, 157, seed)
    expected = beauty.copy()
    want_lit = post_oracle.clean_shade_regions(expected, intensity, material, materials)
    before = lit_classes(intensity, material, [m.t_diffuse for m in materials])
    flipped = want_lit != before
    bars = np.s_[203 // 4 :, : 157 // 3]
    assert flipped.sum() > 200  # specks to recolour
    assert flipped[bars].any() and (before & ~flipped)[bars].any()  # bars that go and bars that stay
    for threads in (1, 2, 3, 5, 8, 16, 64):
        got = beauty.copy()
        lit = clean_shade_regions(got, intensity, material, materials, threads)
        assert np.array_equal(lit, want_lit), threads
        assert np.array_equal(got, expected), threads


def test_display_image_equals_the_numpy_formulation(examples):
    from celhair._core import render as core

    scene, frame = _raw_frame(examples, "character", 13.0, (480, 270), 4)
    colour = ColourPipeline()
    want = post_oracle.display_rgba8(frame.beauty, colour)
    got = display_rgba8(frame.beauty, colour)
    assert 0 < (want[..., 3] == 255).mean() < 1  # opaque and empty pixels, and edges between
    assert core.straight_palette(frame.beauty, 10_000) is not None  # a few colours: by palette
    assert np.array_equal(got, want)
    straight = np.clip(post_oracle.display_rgba8(frame.beauty, colour).astype(np.float32) / 255.0, 0, 1)
    np.testing.assert_allclose(display_pixels(frame.beauty, colour), straight, atol=0.5 / 255 + 1e-6)


def _odd_pixels(beauty: np.ndarray) -> np.ndarray:
    """``beauty`` with uncovered, NaN and infinite pixels and alpha outside [0, 1]."""
    beauty[::7, ::5, 3] = 0.0
    beauty[1, :10, 0] = np.nan
    beauty[2, :10, 1] = np.inf
    beauty[3, :10, 2] = -np.inf
    beauty[4, :10, 3] = np.nan
    beauty[5, :10, 3] = 1.5
    beauty[6, :10, 3] = -0.5
    return beauty


@pytest.mark.parametrize("colours", [40, None])
def test_display_image_by_palette_or_ocio_8_bit_equals_the_float_transform_rounded(colours):
    """A frame of a few colours (through OCIO once a colour) and one of a colour a
    pixel (OCIO's 8-bit display processor over straight RGBA, in slices on threads)
    both give the bytes of the float transform clipped and rounded (to_rgba8 of
    display_rgb), for colours over [0, 1] and below 0, uncovered, NaN and infinite
    pixels and alpha outside [0, 1]: every byte equal."""
    from celhair._core import render as core
    from celhair.render.colour import PARALLEL_PIXELS
    from celhair.render.image import display_rgb

    colour = ColourPipeline()
    rng = np.random.default_rng(11)
    shape = (PARALLEL_PIXELS // 300 + 5, 301)
    pixel_colours = colours or shape[0] * shape[1]
    palette = rng.uniform(-0.2, 3.0, (pixel_colours, 4)).astype(np.float32)
    palette[:, 3] = rng.uniform(0.0, 1.0, pixel_colours)
    beauty = palette[rng.integers(0, pixel_colours, shape)] if colours else palette.reshape(*shape, 4)
    beauty = _odd_pixels(np.ascontiguousarray(beauty))
    assert (core.straight_palette(beauty, 1000) is None) == (colours is None)
    for threads in (1, 2, 3):
        want = core.to_rgba8(display_rgb(beauty, colour, threads), beauty, threads)
        got = display_rgba8(beauty, colour, threads)
        assert np.array_equal(got, want), threads
    assert 0 < (want == 255).mean() and 0 < (want == 0).mean() and 0.2 < ((want > 0) & (want < 255)).mean()


def test_palette_gather_refuses_an_index_past_the_palette():
    from celhair._core import render as core

    index = np.zeros((4, 5), np.uint32)
    index[3, 4] = 2
    with pytest.raises(ValueError, match="palette"):
        core.gather_rgba8(index, np.zeros((2, 4), np.uint8))


def test_object_ids_equal_a_search_per_pixel(examples):
    """The prim of each pixel's id (object_ids, in C++ on threads) equals numpy's
    binary search over the prims' first ids pixel by pixel: on a real frame, on ids in
    gaps between the prims' ranges and past the last, and on sparse huge ids."""
    import dataclasses

    scene, frame = _raw_frame(examples, "character", 13.0, (160, 90), 1)

    def searched(scene, ids):
        firsts = np.array([first for first, _, _ in scene.ids], dtype=np.int64)
        return np.where(ids == 0, -1, np.searchsorted(firsts, ids.astype(np.int64), side="right") - 1)

    assert len(np.unique(object_ids(scene, frame.ids))) > 3
    gappy = dataclasses.replace(scene, ids=[(3, 2, "/A"), (9, 4, "/B"), (20, 1, "/C")])
    rng = np.random.default_rng(2)
    sparse = np.array([[0, 2**31, 5]], np.uint32)
    for ids in (frame.ids, rng.integers(0, 30, (40, 50)).astype(np.uint32), sparse):
        for s in (scene, gappy):
            for threads in (1, 3):
                got = object_ids(s, ids, threads)
                assert got.dtype == np.int64 and np.array_equal(got, searched(s, ids))


@pytest.mark.parametrize("spp", [1, 4])
def test_a_frame_without_cryptomatte_is_the_same_picture(examples, spp):
    """The viewport renders no Cryptomatte coverage (RenderOptions.cryptomatte False):
    the beauty, outlines and every AOV equal a render with it, at 1 sample a pixel and
    at 4 (whose thin-tip outlines read the samples' coverage)."""
    stage = open_stage(examples / "character" / "shot.usda")
    scene = read_scene(stage, 13.0, file="c", resolution=(320, 180))
    with_ids = render_frame(scene, RenderOptions(spp=spp))
    without = render_frame(scene, RenderOptions(spp=spp, cryptomatte=False))
    assert without.coverage_ids is None and without.coverage is None and with_ids.coverage is not None
    assert with_ids.outline.max() > 0.5
    for name in ("beauty", "depth", "ids", "normal", "position", "intensity", "material", "outline", "lit"):
        assert np.array_equal(getattr(without, name), getattr(with_ids, name)), name


def test_threads_do_not_change_the_frame(examples):
    scene = read_scene(
        open_stage(examples / "character" / "shot.usda"), 13.0, file="c", resolution=(320, 180)
    )
    one = render_frame(scene, RenderOptions(spp=4, threads=1))
    many = render_frame(scene, RenderOptions(spp=4, threads=3))
    for a, b in ((one.beauty, many.beauty), (one.outline, many.outline), (one.coverage, many.coverage)):
        assert np.array_equal(a, b)


def test_the_outlines_release_the_gil(examples):
    """While a thread draws the outlines of a 2880x1620 frame (one C++ call), this
    thread keeps waking from 1 ms sleeps; were the GIL held, it could wake only
    around the call, a few times at most."""
    scene, frame = _raw_frame(examples, "character", 13.0, (480, 270), 1)

    def tiled(a):
        return np.ascontiguousarray(np.tile(a, (6, 6) + (1,) * (a.ndim - 2)))

    big = {k: tiled(getattr(frame, k)) for k in ("beauty", "normal", "position", "depth", "ids", "material")}
    obj, settings = object_ids(scene, big["ids"]), _settings(scene)
    wakes, stop, during = [0], threading.Event(), []

    def draw():
        before = wakes[0]
        apply_outlines(
            big["beauty"],
            big["depth"],
            big["normal"],
            big["position"],
            big["ids"],
            obj,
            big["material"],
            settings,
            pixel_angle=0.001,
            camera_origin=scene.camera.origin,
            threads=1,
        )
        during.append(wakes[0] - before)
        stop.set()

    worker = threading.Thread(target=draw)
    worker.start()
    while not stop.is_set():
        time.sleep(0.001)
        wakes[0] += 1
    worker.join(60)
    assert during[0] > 20, f"this thread woke {during[0]} times while the outlines were drawn"
