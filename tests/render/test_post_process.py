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
from celhair.render.shade_regions import clean_shade_regions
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


def test_object_ids_by_table_equal_a_search_per_pixel(examples):
    """The prim of each pixel's id, from a table of the id values, equals the binary
    search over the prims' first ids pixel by pixel: on a real frame, on ids in gaps
    between the prims' ranges and past the last, and on sparse huge ids (searched)."""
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
            got = object_ids(s, ids)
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
