"""What a viewer sees: a gathered wisp reads as one solid lock (no see-through
gaps inside its outline), the character's angel ring is one band across the
crown, its side and back locks read as few large locks, and its shade regions are
clean shapes (no blotches)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from celhair.examples import write_example
from celhair.fileio import open_stage
from celhair.render.renderer import RenderOptions, render_frame
from celhair.render.scene import read_scene
from celhair.render.shade_regions import count_blotches, lit_classes


def prim_coverage(scene, frame, prim: str) -> np.ndarray:
    """(H, W) share of each pixel's samples that hit ``prim`` (per-sample coverage)."""
    first, count = next((f, c) for f, c, p in scene.ids if p == prim)
    ids = frame.coverage_ids
    return np.where((ids >= first) & (ids < first + count), frame.coverage, 0.0).sum(axis=-1)


def test_gathered_wisp_is_one_solid_lock(examples_dir):
    stage = open_stage(examples_dir / "split-merge" / "shot.usda")
    scene = read_scene(stage, 1.0, file="split-merge", resolution=(320, 180))
    frame = render_frame(scene, RenderOptions(spp=4, outlines=False))
    hair = prim_coverage(scene, frame, "/Character/Head/Hair/Wisp")
    lock = ndimage.binary_fill_holes(hair > 0.5)
    assert lock.sum() > 800
    # Inside the lock's outline (two pixels in from it) every sample hits hair.
    inside = ndimage.binary_erosion(lock, iterations=2)
    gaps = inside & (hair < 0.99)
    assert gaps.sum() == 0, f"{gaps.sum()} see-through pixels inside the gathered lock"


@pytest.fixture(scope="module")
def character_front(tmp_path_factory):
    out = tmp_path_factory.mktemp("character-look")
    write_example("character", out)
    stage = open_stage(out / "shot.usda")
    scene = read_scene(stage, 1.0, file="character", resolution=(640, 360))
    return scene, render_frame(scene, RenderOptions(spp=1))


def hair_mask(scene, frame) -> np.ndarray:
    hair = np.zeros(frame.ids.shape, bool)
    for h in scene.hair:
        hair |= (frame.ids >= h.id_base) & (frame.ids < h.id_base + len(h.counts))
    return hair


def test_angel_ring_is_one_band_across_the_crown(character_front):
    scene, frame = character_front
    hair = hair_mask(scene, frame)
    material = scene.materials[scene.hair[0].curve_material[0]]
    highlight = hair & (frame.intensity[..., 0] > material.t_specular)
    labels, count = ndimage.label(highlight)
    assert count >= 1
    sizes = ndimage.sum(highlight, labels, index=np.arange(1, count + 1))
    ring = labels == 1 + int(np.argmax(sizes))
    # Most of the highlight above the eyes is that one component ...
    rows = np.nonzero(ring.any(axis=1))[0]
    band = highlight[: rows.max() + 1]
    assert ring.sum() >= 0.9 * band.sum()
    # ... and at its height it spans at least 60 % of the hair's width.
    row = int(np.median(np.nonzero(ring)[0]))
    cols = np.nonzero(ring[row])[0]
    hair_cols = np.nonzero(hair[row])[0]
    span = (cols.max() - cols.min() + 1) / (hair_cols.max() - hair_cols.min() + 1)
    assert span >= 0.6, f"the ring spans {span:.0%} of the hair at row {row}"


def prim_mask(scene, frame, names: set[str]) -> np.ndarray:
    """(H, W) pixels whose centre sample hits one of the prims named ``names``."""
    mask = np.zeros(frame.ids.shape, bool)
    for first, count, path in scene.ids:
        if path.rsplit("/", 1)[1] in names:
            mask |= (frame.ids >= first) & (frame.ids < first + count)
    return mask


def test_side_and_back_locks_read_as_few_large_locks(character_front):
    """In the default view, a row halfway down the hanging side and back hair (from
    the top of the back hair seen to the lowest lock pixel) crosses one lock on each
    side of the face; the earlier groom, whose wisps parted over the lower half of
    the hang, crossed three strands there."""
    scene, frame = character_front
    locks = prim_mask(scene, frame, {"SideLeft", "SideRight", "Back"})
    top = np.nonzero(prim_mask(scene, frame, {"Back"}).any(axis=1))[0].min()
    bottom = np.nonzero(locks.any(axis=1))[0].max()
    row = locks[(top + bottom) // 2]
    half = row.size // 2
    runs = [ndimage.label(side)[1] for side in (row[:half], row[half:])]
    assert runs == [1, 1], f"the row crosses {runs} separate strands (left, right half)"


def test_character_shade_regions_have_no_blotches_at_1280x720(tmp_path):
    """At 1280x720, one frame of the turned head: no shade region under 16 pixels
    away from silhouettes and outlines (counted on the classes the beauty shows);
    the marcher's own pixel-centre classes have them, which the cleanup removes."""
    write_example("character", tmp_path)
    stage = open_stage(tmp_path / "shot.usda")
    scene = read_scene(stage, 13.0, file="character")
    assert (scene.width, scene.height) == (1280, 720)
    frame = render_frame(scene, RenderOptions(spp=1))
    edges = frame.outline > 0
    table = [m.t_diffuse for m in scene.materials]
    before = count_blotches(lit_classes(frame.intensity, frame.material, table), frame.material, edges)
    after = count_blotches(frame.lit, frame.material, edges)
    print(f"shade blotches at frame 13: {before} before the cleanup, {after} after")
    assert before > 0  # the raw classes do speckle: the test can fail
    assert after == 0
    # The beauty shows those classes: recoloured specks carry the diffuse colour.
    changed = frame.lit != lit_classes(frame.intensity, frame.material, table)
    assert changed.sum() >= before


def test_inner_outline_is_continuous_where_a_wisp_passes_just_in_front_of_another(tmp_path):
    """Two wisps of one prim, the horizontal one 12 mm in front of the diagonal one
    (1 % of the camera distance, under the depth-jump rule's 3 %): an outline runs
    along the front wisp's edge over the whole crossing, without gaps."""
    from tests.render.stages import straight, write_stage

    front = straight(0.0, 0.004, 1.0)
    front["points"][:, 1] = -0.012
    back = straight(0.0, 0.004, 1.0)
    back["points"][:, 2] = 0.5 * back["points"][:, 0]  # a diagonal behind it
    path = write_stage(tmp_path / "crossing.usda", [front, back], 0.35, resolution=(128, 128))
    stage = open_stage(path)
    scene = read_scene(stage, 1.0, file=str(path))
    frame = render_frame(scene, RenderOptions(spp=1))
    first = scene.ids[0][0]
    front_px = frame.ids == first  # the first curve's pixels
    back_px = frame.ids == first + 1
    assert front_px.sum() > 100 and back_px.sum() > 100
    # Columns where the back wisp shows directly above the front wisp's top edge.
    top = np.argmax(front_px, axis=0)
    cols = [
        x for x in range(frame.ids.shape[1]) if front_px[:, x].any() and top[x] > 0 and back_px[top[x] - 1, x]
    ]
    assert len(cols) >= 4
    lined = [frame.outline[top[x] : top[x] + 2, x].max() > 0.5 for x in cols]
    assert all(lined), f"outline gaps at columns {[x for x, ok in zip(cols, lined, strict=True) if not ok]}"


def test_silhouette_line_keeps_its_width_to_the_end_of_a_thinning_tip(tmp_path):
    """One skeleton thinning to a point, side-on, lines 2 px wide at 4 samples per
    pixel: in every column where the tip covers a quarter of a pixel or more, the
    line's coverage summed down the column is about the chosen width (two lines
    while the tip is wide, one where they merge), also where the tip is thinner
    than a pixel and the pixel-centre samples miss it (there, before, no line)."""
    from celhair.render.toon import ToonMaterial
    from tests.render.stages import write_stage

    width, nodes = 2.0, 9
    x = np.linspace(-0.09, 0.06, nodes)
    tip = dict(
        points=np.stack([x, np.zeros(nodes), np.zeros(nodes)], axis=1),
        radius=np.linspace(0.008, 0.0, nodes) + 1e-5,
        weight=np.ones(nodes),
    )
    material = ToonMaterial(outline_width=width)
    path = write_stage(tmp_path / "tip.usda", [tip], 0.35, resolution=(192, 96), material=material)
    scene = read_scene(open_stage(path), 1.0, file=str(path))
    lined = render_frame(scene, RenderOptions(spp=4))
    bare = render_frame(scene, RenderOptions(spp=4, outlines=False))
    hair = bare.beauty[..., 3].sum(axis=0)
    line = lined.outline.sum(axis=0)
    along = np.nonzero(hair >= 0.25)[0]
    missed = along[(lined.ids[:, along] == 0).all(axis=0)]  # sub-pixel: no centre hit
    assert len(missed) >= 8
    # Two lines while the tip is wide, a pixel more at a corner where its edge steps.
    assert line[along].max() <= 2.0 * width + 1.0, f"line widths {line[along].round(2)}"
    assert np.median(line[missed]) >= 0.95 * width, f"line widths {line[missed].round(2)}"
    # Where the centre-sample line hands over to the tip's own, it may narrow a little.
    assert line[along].min() >= 0.55 * width, f"line widths {line[along].round(2)}"
