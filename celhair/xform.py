"""Transform helpers shared by the engines (USD row-vector matrices, ``world = [p, 1] @ M``)."""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdGeom


def uniform_scale(matrix: np.ndarray) -> float:
    """The length scale of a matrix's linear part: the cube root of |det| of its
    upper-left 3x3 block (a 4x4 transform or a 3x3 map). Radii, collider sizes and
    reach distances scale by it, so a non-uniform scale grows them by the mean factor."""
    m = np.asarray(matrix, dtype=np.float64)
    return abs(float(np.linalg.det(m[:3, :3]))) ** (1.0 / 3.0)


def head_frame(stage: Usd.Stage, hair_prims: list[str], time: Usd.TimeCode) -> tuple[np.ndarray, str]:
    """The head-local shading frame of the paper's eqs. 18-23 (rows E_x, E_y, E_z,
    world space) and the head prim's path: the local-to-world axes of the hair's
    nearest ancestor Xform named ``Head``, else the world axes with E_z along the
    stage's up axis (path "")."""
    cache = UsdGeom.XformCache(time)
    for path in hair_prims:
        prim = stage.GetPrimAtPath(path).GetParent()
        while prim and not prim.IsPseudoRoot():
            if prim.GetName().lower() == "head" and prim.IsA(UsdGeom.Xformable):
                m = np.array(cache.GetLocalToWorldTransform(prim), dtype=np.float64)[:3, :3]
                frame = m / np.linalg.norm(m, axis=1, keepdims=True)
                return frame.astype(np.float32), str(prim.GetPath())
            prim = prim.GetParent()
    if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y:
        return np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], np.float32), ""
    return np.eye(3, dtype=np.float32), ""
