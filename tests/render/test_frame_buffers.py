"""A frame's buffers are the blocks the frame before freed (BlockCache), small frames'
too: a viewport or a sequence renders frame after frame, and fresh pages cost a kernel
fault and a zeroed page each."""

from __future__ import annotations

import resource

import numpy as np

from celhair.fileio import open_stage
from celhair.render.renderer import RenderOptions, build_layers, build_surfaces, render_frame
from celhair.render.scene import read_scene


def _minor_faults() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def test_a_small_frame_reuses_the_pages_of_the_frame_before(examples_dir):
    shot = examples_dir / "side-tail" / "shot.usda"
    scene = read_scene(open_stage(shot), 1.0, file=str(shot), resolution=(240, 135))
    layers, surfaces = build_layers(scene, "lipschitz"), build_surfaces(scene)
    options = RenderOptions(threads=2)
    frame = render_frame(scene, options, layers=layers, surfaces=surfaces)
    pages = sum(a.nbytes for a in vars(frame).values() if isinstance(a, np.ndarray)) // 4096
    assert frame.alpha.any() and pages > 400  # buffers of 130-520 KB: below the old 1 MB floor
    faults = []
    for _ in range(4):
        frame = None  # freed before the next renders, as a sequence drops its frames
        before = _minor_faults()
        frame = render_frame(scene, options, layers=layers, surfaces=surfaces)
        faults.append(_minor_faults() - before)
    # each frame's buffers came from the last one's (a handful of pages faulted in at most)
    assert max(faults) < pages // 10, (faults, pages)
