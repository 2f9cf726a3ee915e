"""``paper`` and ``lipschitz`` march the same surface: on both examples their hair
silhouettes agree (IoU >= 0.999) and their toon shading classes (highlight or
not, lit or shade) differ on at most 0.5 % of the pixels both cover."""

from __future__ import annotations

import numpy as np
import pytest

from celhair.fileio import open_stage
from celhair.render.renderer import RenderOptions, render_frame
from celhair.render.scene import read_scene

RESOLUTION = (320, 180)


def hair_mask(scene, frame) -> np.ndarray:
    return (frame.ids > 0) & (frame.ids <= scene.hair_curve_count)


def shading_class(scene, frame) -> np.ndarray:
    t_spec = np.array([m.t_specular for m in scene.materials])[np.maximum(frame.material, 0)]
    t_diff = np.array([m.t_diffuse for m in scene.materials])[np.maximum(frame.material, 0)]
    return 2 * (frame.intensity[..., 0] > t_spec) + (frame.intensity[..., 1] > t_diff)


@pytest.mark.parametrize("example", ["side-tail", "split-merge"])
def test_paper_and_lipschitz_agree(examples_dir, example):
    stage = open_stage(examples_dir / example / "shot.usda")
    scene = read_scene(stage, 13.0, file=example, resolution=RESOLUTION)
    paper = render_frame(scene, RenderOptions(mode="paper", outlines=False))
    lipschitz = render_frame(scene, RenderOptions(mode="lipschitz", outlines=False))
    a, b = hair_mask(scene, paper), hair_mask(scene, lipschitz)
    assert a.sum() > 500  # the hair is in view
    iou = (a & b).sum() / (a | b).sum()
    assert iou >= 0.999, iou
    both = a & b
    differ = (shading_class(scene, paper) != shading_class(scene, lipschitz)) & both
    assert differ.sum() <= 0.005 * both.sum(), (differ.sum(), both.sum())
    # the lipschitz march evaluates the field far fewer times per ray
    assert lipschitz.stats["steps"] < paper.stats["steps"]
