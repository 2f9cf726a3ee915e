"""A hair layer rebuilt for a few changed curves (the editor's drag) marches every ray
exactly as a layer built afresh from the new arrays: its field, its packet scene and
its span capsules (the unchanged spans' kept, the changed curves' computed anew)."""

from __future__ import annotations

import numpy as np
import pytest

from celhair._core import render as core
from tests.procedurals import grooms
from tests.render.stages import hair_layer

SETTINGS = dict(
    mode="lipschitz", paper_step=1e-3, bisection_steps=20, normal_delta=1e-5, tolerance=0.4 * 0.83 / 320
)


def _rays(sk, count: int, seed: int):
    """Rays from a sphere around the groom towards points near its skeletons."""
    rng = np.random.default_rng(seed)
    targets = grooms.sample_points(sk, count, seed=seed).astype(np.float64)
    centre = sk.points.mean(axis=0)
    away = rng.normal(size=(count, 3))
    origins = centre + 0.5 * away / np.linalg.norm(away, axis=1, keepdims=True)
    directions = targets - origins
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return origins.astype(np.float32), directions.astype(np.float32)


@pytest.mark.parametrize("curves, drop_node", [([3], False), ([0, 50, 119], False), ([7], True)])
def test_a_layer_rebuilt_for_changed_curves_marches_as_one_built_afresh(curves, drop_node):
    sk = grooms.random_groom(7, curves=120, nodes=12, radius=0.012)
    points, radius = sk.points.astype(np.float32).copy(), sk.radius.astype(np.float32).copy()
    counts, weight = sk.counts.astype(np.int32).copy(), sk.weight.astype(np.float32).copy()
    before = hair_layer(points, counts, radius, weight, sk.threshold)
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    for c in curves:
        points[first[c] + 2 : first[c] + counts[c] - 2] += np.float32(0.006)
        radius[first[c] + 3] *= np.float32(1.5)
    if drop_node:  # other node counts: the layer is built afresh
        keep = np.ones(len(points), bool)
        keep[first[curves[0]] + 4] = False
        points, radius, weight = points[keep], radius[keep], weight[keep]
        counts[curves[0]] -= 1
    material = np.zeros(len(counts), np.int32)
    rebuilt = before.with_changed_curves(
        points, counts, radius, weight, sk.threshold, np.array(curves, np.uint32), material, 1
    )
    fresh = hair_layer(points, counts, radius, weight, sk.threshold)
    origins, directions = _rays(sk, 6000, seed=11)
    tfar = 1.0
    march = core.MarchSettings(**SETTINGS)
    got = rebuilt.march(origins, directions, tfar, march)
    want = fresh.march(origins, directions, tfar, march)
    old = before.march(origins, directions, tfar, march)
    assert want[0].sum() > 1000  # most rays hit the hair
    assert not np.array_equal(want[1], old[1])  # the edit moved the surface
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("nodes", [12, 30])
def test_a_layer_marches_the_same_with_its_cell_grid_or_without(nodes):
    # A render layer builds its field's cell grid only where a curve has more than 16
    # spans: on shorter curves the closest point's second stage scans the curve and
    # visits exactly the spans the grid's lists would, so every ray marches bit for bit
    # as with the grid.
    sk = grooms.random_groom(5, curves=60, nodes=nodes, radius=0.012)
    arrays = (
        sk.points.astype(np.float32),
        sk.counts.astype(np.int32),
        sk.radius.astype(np.float32),
        sk.weight.astype(np.float32),
        sk.threshold,
        "naturalCubic",
        "exact",
        "curve",
        np.zeros(len(sk.counts), np.int32),
        1,
    )
    default = core.HairLayer(*arrays)
    gridded = core.HairLayer(*arrays, cell_grid="always")
    assert gridded.has_cell_grid and default.has_cell_grid == (nodes - 1 > 16)
    origins, directions = _rays(sk, 4000, seed=2)
    march = core.MarchSettings(**SETTINGS)
    got, want = default.march(origins, directions, 1.0, march), gridded.march(origins, directions, 1.0, march)
    assert want[0].sum() > 500
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="cell grid"):
        core.HairLayer(*arrays, cell_grid="sometimes")
