"""One 100,000-node curve cooks: the lattice work stays local to the curve (a cell
grid capped per side, block bounds over the whole curve and empty second-stage lists
read as "scan everything" once made this quadratic, > 4 minutes).

The mesh runs the whole length with the same surface along every metre, and its
vertex count per node is the 1,000-node curve's."""

from __future__ import annotations

import numpy as np

from celhair.fileio import open_stage
from celhair.procedurals.cook import cook_mesh_frame
from celhair.procedurals.field import Field
from tests.render.stages import hanging_curve

VOXEL = 0.002
RADIUS = 0.002  # hanging_curve's


def _mesh(tmp_path, nodes):
    field = Field.from_stage(open_stage(hanging_curve(tmp_path, nodes)))
    return field, cook_mesh_frame(field, VOXEL)


def test_a_100k_node_curve_cooks_to_a_tube_along_its_whole_length(tmp_path):
    _, small = _mesh(tmp_path, 1_000)
    _, mesh = _mesh(tmp_path, 100_000)
    z = mesh.points[:, 2]
    length = (100_000 - 1) * VOXEL
    assert z.min() < -length + 0.01 and z.max() > -0.02  # from end to end (at a coarse voxel)
    assert np.isfinite(mesh.normals).all() and mesh.faces.max() < len(mesh.points)
    per_node = len(mesh.points) / 100_000
    assert abs(per_node / (len(small.points) / 1_000) - 1.0) < 0.05
    # The same surface everywhere along: every interior metre holds as many vertices.
    counts = np.histogram(z, bins=np.arange(-int(length), 0.0, 1.0))[0][1:-1]
    assert counts.min() > 0.95 * np.median(counts) and counts.max() < 1.05 * np.median(counts)
    # Every vertex lies within the tube's reach of the curve (radius, plus a voxel of
    # marching-cubes error) around the wobbling axis x = r/2 sin(t / 0.05), t = -z.
    p = mesh.points.astype(np.float64)
    axis_x = 0.5 * RADIUS * np.sin(np.clip(-p[:, 2], 0.0, length) / 0.05)
    assert np.hypot(p[:, 0] - axis_x, p[:, 1]).max() < RADIUS + VOXEL
