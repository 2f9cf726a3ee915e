"""The block-culled lattice sampler behind ``cook --to mesh``: every lattice point
has the sign of f, and every marching cube whose corners change sign has corners
equal to f (so the polygonised surface is that of the exact field)."""

from __future__ import annotations

import numpy as np
import pytest
from celhair.procedurals.field import Field

from tests.procedurals import grooms


@pytest.mark.parametrize("mode,block", [("default", 3), ("paper", 2), ("default", 5)])
def test_sample_grid_is_sign_exact_and_exact_where_the_surface_is(mode, block):
    sk = grooms.random_groom(21, curves=6, nodes=6)
    field = Field([sk], mode=mode)
    lo, hi = field.bounds()
    voxel = 0.003
    origin = lo - voxel
    shape = tuple(int(np.ceil((hi[k] - lo[k]) / voxel)) + 3 for k in range(3))
    volume, evaluations = field.core.sample_grid(tuple(origin), voxel, shape, block)
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).reshape(-1, 3)
    dense = field.value((origin + idx * voxel).astype(np.float32)).reshape(shape)
    assert evaluations < 0.6 * dense.size  # the culling does cull
    np.testing.assert_array_equal(volume > 0, dense > 0)
    inside = dense > 0
    corners = [
        inside[i : i + shape[0] - 1, j : j + shape[1] - 1, k : k + shape[2] - 1]
        for i in (0, 1)
        for j in (0, 1)
        for k in (0, 1)
    ]
    crossing = np.logical_or.reduce(corners) & ~np.logical_and.reduce(corners)
    assert crossing.sum() > 1000
    near = np.zeros(shape, bool)
    for i in (0, 1):
        for j in (0, 1):
            for k in (0, 1):
                near[i : i + shape[0] - 1, j : j + shape[1] - 1, k : k + shape[2] - 1] |= crossing
    # Exact up to float rounding (the candidate lists differ from the point query's).
    np.testing.assert_allclose(volume[near], dense[near], rtol=1e-5, atol=1e-5)
    # Far outside every box the value is exactly -threshold.
    assert volume[0, 0, 0] == np.float32(-sk.threshold)


def test_value_bounds_hold_for_lipschitz_boxes():
    sk = grooms.random_groom(4)
    field = Field([sk])
    rng = np.random.default_rng(0)
    lo = grooms.sample_points(sk, 100, 3)
    hi = lo + rng.uniform(0.001, 0.01, (100, 3)).astype(np.float32)
    bound = field.core.lipschitz_boxes(lo, hi)
    u = rng.uniform(size=(100, 2, 40, 3))
    a = lo[:, None, :] + u[:, 0] * (hi - lo)[:, None, :]
    b = lo[:, None, :] + u[:, 1] * (hi - lo)[:, None, :]
    fa = field.value(a.reshape(-1, 3).astype(np.float32)).reshape(100, 40)
    fb = field.value(b.reshape(-1, 3).astype(np.float32)).reshape(100, 40)
    dist = np.linalg.norm((a - b), axis=2)
    assert np.all(np.abs(fa - fb) <= bound[:, None] * dist + 1e-6)
