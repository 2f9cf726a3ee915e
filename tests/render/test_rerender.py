"""Re-rendering after an edit of the hair (render/rerender.py): the tiles an edit can
reach are marched again and the rest copied, and the frame is the whole render's bit
for bit; anything else changed renders the whole frame."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from celhair.fileio import open_stage
from celhair.render import rerender
from celhair.render.renderer import (
    MARCH_BUFFERS,
    RenderOptions,
    build_layer,
    build_surfaces,
    changed_curves,
    rebuild_layer,
    render_frame,
)
from celhair.render.scene import read_scene

OPTIONS = RenderOptions(cryptomatte=False, threads=2)  # the viewport's
BUFFERS = ("beauty", "normal", "position", "depth", "ids", "intensity", "material", "outline", "lit")


@pytest.fixture(scope="module")
def tail(examples_dir):
    """The side tail at 320x180, its layers and surfaces built, and a recorded frame."""
    shot = examples_dir / "side-tail" / "shot.usda"
    scene = read_scene(open_stage(shot), 1.0, file=str(shot), resolution=(320, 180))
    layers, surfaces = [build_layer(h, "lipschitz") for h in scene.hair], build_surfaces(scene)
    frame = render_frame(scene, OPTIONS, layers=layers, surfaces=surfaces, keep_march=True)
    return scene, layers, surfaces, frame, rerender.MarchRecord(frame.march, scene, OPTIONS, layers, surfaces)


def _visible_curve(scene, frame) -> int:
    """The curve most pixels of the frame's middle show."""
    h, w = frame.ids.shape
    ids = frame.ids[h // 3 : 2 * h // 3, w // 3 : 2 * w // 3]
    ids = ids[(ids > 0) & (ids <= scene.hair_curve_count)]
    return int(np.bincount(ids).argmax()) - scene.hair[0].id_base


def _moved(scene, layers, curve: int, offset, whole: bool = False):
    """The scene with `curve`'s middle node (or all of it) moved, and its layers rebuilt
    for that curve."""
    hair = scene.hair[0]
    first = int(hair.counts[:curve].sum())
    nodes = slice(first, first + int(hair.counts[curve])) if whole else first + int(hair.counts[curve]) // 2
    points = hair.points.copy()
    points[nodes] += np.asarray(offset, np.float32)
    edited = dataclasses.replace(hair, points=points)
    layer = rebuild_layer(layers[0], edited, changed_curves(hair, edited))
    return dataclasses.replace(scene, hair=[edited, *scene.hair[1:]]), [layer, *layers[1:]]


@pytest.mark.parametrize(
    "offset, whole",
    [
        ((0.0, -0.03, 0.01), False),  # a drag
        ((0.01, 0.0, -0.02), False),
        ((0.0, 0.0, 0.12), True),  # a whole skeleton moved off its place: the old one's tiles too
    ],
)
def test_a_rerender_after_an_edit_is_the_whole_render_bit_for_bit(tail, offset, whole):
    scene, layers, surfaces, frame, record = tail
    edited, new_layers = _moved(scene, layers, _visible_curve(scene, frame), offset, whole)
    tiles = rerender.plan(record, edited, OPTIONS, new_layers, surfaces)
    assert tiles is not None and 0.0 < tiles.mean() < 0.5  # some tiles, far from all
    again = render_frame(edited, OPTIONS, layers=new_layers, surfaces=surfaces, reuse=(record.buffers, tiles))
    whole = render_frame(edited, OPTIONS, layers=new_layers, surfaces=surfaces)
    assert np.any(whole.ids != frame.ids)  # the edit shows
    for name in BUFFERS:
        np.testing.assert_array_equal(getattr(again, name), getattr(whole, name), err_msg=name)
    assert again.stats["rays"] < whole.stats["rays"]  # the copied tiles marched nothing
    # and a layer built afresh from the edited arrays renders the same frame
    fresh = render_frame(edited, OPTIONS, layers=[build_layer(h, "lipschitz") for h in edited.hair])
    np.testing.assert_array_equal(fresh.beauty, whole.beauty)


def test_the_recorded_march_buffers_are_the_frame_before_its_finishing(tail):
    scene, layers, surfaces, frame, record = tail
    assert set(frame.march) == set(MARCH_BUFFERS)
    for name in ("normal", "depth", "ids", "material"):
        np.testing.assert_array_equal(frame.march[name], getattr(frame, name))
    # the finishing passes drew outlines into the beauty, not into the record
    assert np.any(frame.march["beauty"] != frame.beauty)
    nothing = np.zeros_like(rerender.plan(record, scene, OPTIONS, layers, surfaces))
    same = render_frame(scene, OPTIONS, layers=layers, surfaces=surfaces, reuse=(record.buffers, nothing))
    assert same.stats["rays"] == 0
    for name in BUFFERS:
        np.testing.assert_array_equal(getattr(same, name), getattr(frame, name), err_msg=name)


def test_anything_but_the_hair_changed_renders_the_whole_frame(tail):
    scene, layers, surfaces, frame, record = tail
    assert not rerender.plan(record, scene, OPTIONS, layers, surfaces).any()  # nothing changed
    camera = dataclasses.replace(scene.camera, origin=scene.camera.origin + np.array([0.0, 0.0, 0.01]))
    others = [
        (dataclasses.replace(scene, camera=camera), OPTIONS, surfaces),
        (dataclasses.replace(scene, lights=-scene.lights), OPTIONS, surfaces),
        (scene, dataclasses.replace(OPTIONS, outlines=False), surfaces),
        (scene, dataclasses.replace(OPTIONS, cryptomatte=True), surfaces),
        (scene, dataclasses.replace(OPTIONS, spp=4, adaptive=True), surfaces),
        (scene, OPTIONS, build_surfaces(scene)),  # other meshes (as built: another scene)
    ]
    for other, options, other_surfaces in others:
        assert rerender.plan(record, other, options, layers, other_surfaces) is None
    assert rerender.plan(None, scene, OPTIONS, layers, surfaces) is None
    # a radius edit that moves the layer's march chunk
    hair = scene.hair[0]
    thick = dataclasses.replace(hair, radius=hair.radius * np.float32(1.6))
    layer = build_layer(thick, "lipschitz")
    assert layer.chunk != layers[0].chunk
    assert rerender.plan(record, dataclasses.replace(scene, hair=[thick]), OPTIONS, [layer], surfaces) is None


def test_the_dirty_tiles_hold_every_pixel_whose_ray_crosses_a_box(tail):
    scene = tail[0]
    camera, w, h = scene.camera, scene.width, scene.height
    rng = np.random.default_rng(3)
    # pixel-centre rays as the marcher casts them (renderer.cpp, trace)
    px, py = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    a = (px / w * 2.0 - 1.0) * camera.tan_x + camera.offset_x
    b = (1.0 - py / h * 2.0) * camera.tan_y + camera.offset_y
    d = -camera.back + a[..., None] * camera.right + b[..., None] * camera.up
    centre = np.asarray(scene.hair[0].points, np.float64).mean(axis=0)
    for _ in range(20):
        lo = centre + rng.normal(0.0, 0.08, 3)
        box = np.stack([lo, lo + rng.uniform(0.002, 0.05, 3)])[None].astype(np.float32)
        tiles = rerender.dirty_tiles(camera, w, h, box)
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = (box[0, 0] - camera.origin) / d
            t1 = (box[0, 1] - camera.origin) / d
        enter = np.minimum(t0, t1).max(axis=-1)
        leave = np.maximum(t0, t1).min(axis=-1)
        crossing = (enter <= leave) & (leave > 0)
        assert crossing.any()
        ys, xs = np.nonzero(crossing)
        assert tiles[ys // rerender.TILE, xs // rerender.TILE].all()
        assert tiles.mean() < 0.5
    behind = np.stack([camera.origin - 0.1, camera.origin + 0.1])[None].astype(np.float32)
    assert rerender.dirty_tiles(camera, w, h, behind).all()
    assert not rerender.dirty_tiles(camera, w, h, np.empty((0, 2, 3), np.float32)).any()


def test_a_rerender_refuses_buffers_that_are_not_an_image_of_its_size(tail):
    scene, layers, surfaces, frame, record = tail
    tiles = np.zeros((45, 80), np.uint8)
    small = read_scene(open_stage(scene.file), 1.0, file=scene.file, resolution=(160, 90))
    with pytest.raises(ValueError, match="one flag per tile"):
        render_frame(small, OPTIONS, layers=layers, surfaces=surfaces, reuse=(record.buffers, tiles))
    small_tiles = np.zeros((23, 40), np.uint8)
    with pytest.raises(ValueError, match="an image of this size"):
        render_frame(small, OPTIONS, layers=layers, surfaces=surfaces, reuse=(record.buffers, small_tiles))
    with pytest.raises(ValueError, match="1 spp"):
        render_frame(
            scene,
            dataclasses.replace(OPTIONS, spp=2),
            layers=layers,
            surfaces=surfaces,
            reuse=(record.buffers, tiles),
        )
