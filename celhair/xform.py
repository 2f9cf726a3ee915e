"""Transform helpers shared by the engines (USD row-vector matrices, ``world = [p, 1] @ M``)."""

from __future__ import annotations

import numpy as np


def uniform_scale(matrix: np.ndarray) -> float:
    """The length scale of a matrix's linear part: the cube root of |det| of its
    upper-left 3x3 block (a 4x4 transform or a 3x3 map). Radii, collider sizes and
    reach distances scale by it, so a non-uniform scale grows them by the mean factor."""
    m = np.asarray(matrix, dtype=np.float64)
    return abs(float(np.linalg.det(m[:3, :3]))) ** (1.0 / 3.0)
