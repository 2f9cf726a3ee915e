"""The renderer gathers a ray's span boxes a chunk of ray at a time (doubling while no
surface is found) and skips the chunks a closest-hit query proves empty; what it finds
must be what one march over the whole ray finds (HairLayer.march gathers every box at
once). The groom here is built to need both: rows of wisps one behind the other, far
apart along the view, so that most rays graze a front wisp's support without meeting
its surface and go on through empty chunks to one behind, or through them all."""

from __future__ import annotations

import numpy as np

from celhair.fileio import open_stage
from celhair.render.renderer import RenderOptions, build_layers, march_settings, render_frame
from celhair.render.scene import read_scene
from tests.render.stages import write_stage

RESOLUTION = (96, 64)
RADIUS = 0.004


def wisp(y: float, z: float, nodes: int = 7) -> dict:
    """A straight wisp across the view at depth y (the camera looks along +y) and height z."""
    x = np.linspace(-0.06, 0.06, nodes)
    points = np.stack([x, np.full(nodes, y), np.full(nodes, z + 0.002 * np.sin(7.0 * x / 0.06))], axis=1)
    return dict(points=points, radius=np.full(nodes, RADIUS), weight=np.ones(nodes))


def pixel_rays(camera, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions through the pixel centres (row-major) and their cosines to the view axis."""
    px, py = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    d = camera.unproject(px.reshape(-1), py.reshape(-1), np.ones(px.size), width, height) - camera.origin
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d, -(d @ camera.back)


def test_chunked_render_finds_what_one_march_over_the_whole_ray_finds(tmp_path):
    # Rows 0.1 apart in depth (tens of chunks), each row's wisps offset in height by
    # a little more than their iso radius from the row in front's.
    curves = [wisp(0.1 * row, 0.009 * (k - 2) + 0.0035 * row) for row in range(5) for k in range(5)]
    path = write_stage(tmp_path / "rows.usda", curves, 0.5, resolution=RESOLUTION)
    scene = read_scene(open_stage(path), 1.0, file=str(path), resolution=RESOLUTION)
    (layer,) = build_layers(scene, "lipschitz")
    frame = render_frame(scene, RenderOptions(outlines=False, threads=2), layers=[layer])
    st = frame.stats
    assert st["rays"] > 0

    camera = scene.camera
    directions, cosine = pixel_rays(camera, *RESOLUTION)
    origins = np.broadcast_to(camera.origin, directions.shape)
    settings = march_settings(scene, "lipschitz")
    hit, t, _ = layer.march(
        np.ascontiguousarray(origins, np.float32),
        np.ascontiguousarray(directions, np.float32),
        np.float32(camera.far),
        settings,
    )
    hit = hit.astype(bool)
    assert hit.sum() > 0.2 * hit.size  # the rows cover the frame
    # Rays that reach a row behind the first: their hits lie well behind the nearest.
    assert (t[hit] > t[hit].min() + 0.15).sum() > 0.05 * hit.size
    rendered = (frame.ids > 0).reshape(-1)
    depth = frame.depth.reshape(-1)
    # The same pixels hit, and at the same depth within the hit tolerance (each march
    # steps over slivers thinner than its smallest step: a few may differ).
    differ = hit != rendered
    assert differ.sum() <= max(2, hit.size // 500), np.flatnonzero(differ)[:10]
    both = hit & rendered
    t_render = depth[both] / cosine[both]
    tolerance = 2.0 * settings.tolerance * t[both]
    assert np.all(np.abs(t_render - t[both]) <= tolerance), np.max(np.abs(t_render - t[both]) / tolerance)
