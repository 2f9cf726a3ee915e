"""The pinhole camera a render sees: a ``UsdGeom.Camera`` at a time code, its
apertures conformed to the image's aspect ratio.

Parameters come from the camera prim (USD units: focal length and apertures in
the same unit, tenths of a scene unit by convention; only their ratios matter
here): ``focalLength``, ``horizontalAperture``, ``verticalAperture``, the two
aperture offsets and ``clippingRange``. When the image aspect differs from the
aperture's, the aperture is expanded to fit (UsdRender's default
``aspectRatioConformPolicy = "expandAperture"``). Only perspective cameras are
supported.

Minimal USD::

    def Camera "Main" {
        float focalLength = 50
        float horizontalAperture = 36
        float verticalAperture = 20.25
        float2 clippingRange = (0.05, 100)
        double3 xformOp:translate = (0, -1.6, 1.4)
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pxr import Usd, UsdGeom

from celhair.errors import CelHairError


@dataclasses.dataclass(frozen=True)
class PinholeCamera:
    """A camera in world space: origin, unit axes (it looks along -back) and the
    half extents of its image plane at distance 1."""

    path: str
    origin: np.ndarray  # (3,)
    right: np.ndarray
    up: np.ndarray
    back: np.ndarray
    tan_x: float
    tan_y: float
    offset_x: float
    offset_y: float
    near: float
    far: float
    camera_to_world: np.ndarray  # (4, 4) row-vector convention

    def project(self, points: np.ndarray, width: int, height: int) -> np.ndarray:
        """Pixel coordinates (x right, y down; pixel centres at +0.5) of world points (N, 3)."""
        rel = np.asarray(points, dtype=np.float64) - self.origin
        z = -(rel @ self.back)
        a = (rel @ self.right) / z - self.offset_x
        b = (rel @ self.up) / z - self.offset_y
        u = a / self.tan_x
        v = b / self.tan_y
        return np.stack([(u + 1.0) * 0.5 * width, (1.0 - v) * 0.5 * height], axis=1)

    def unproject(self, x, y, depth, width: int, height: int) -> np.ndarray:
        """The world points at view depth ``depth`` under pixels (x, y) (scalars or
        arrays of one shape; the inverse of project): shape (..., 3)."""
        a = ((np.asarray(x, np.float64) / width) * 2.0 - 1.0) * self.tan_x + self.offset_x
        b = (1.0 - (np.asarray(y, np.float64) / height) * 2.0) * self.tan_y + self.offset_y
        depth = np.asarray(depth, np.float64)
        return self.origin + depth[..., None] * (
            a[..., None] * self.right + b[..., None] * self.up - self.back
        )

    def crop(self, x0: int, y0: int, w: int, h: int, width: int, height: int) -> PinholeCamera:
        """The camera whose w x h image is the window of pixels [x0, x0 + w) x [y0, y0 + h)
        of this camera's width x height image (the same rays, pixel for pixel): a
        region rendered at the full frame's pixel density."""
        return dataclasses.replace(
            self,
            tan_x=self.tan_x * w / width,
            tan_y=self.tan_y * h / height,
            offset_x=self.offset_x + ((x0 + 0.5 * w) / width * 2.0 - 1.0) * self.tan_x,
            offset_y=self.offset_y + (1.0 - (y0 + 0.5 * h) / height * 2.0) * self.tan_y,
        )


def read_camera(
    prim: Usd.Prim,
    time: Usd.TimeCode,
    width: int,
    height: int,
    *,
    pixel_aspect: float = 1.0,
    file: str | None = None,
) -> PinholeCamera:
    """The PinholeCamera of a UsdGeom.Camera prim at ``time`` for a width x height image."""
    camera = UsdGeom.Camera(prim)
    if not camera:
        raise CelHairError(
            f"is a {prim.GetTypeName() or 'typeless prim'}, not a Camera",
            file=file,
            prim=str(prim.GetPath()),
            fix="pass the path of a UsdGeom.Camera prim with --camera",
        )
    where = dict(file=file, prim=str(prim.GetPath()))
    if camera.GetProjectionAttr().Get(time) == UsdGeom.Tokens.orthographic:
        raise CelHairError("orthographic cameras are not supported", **where, fix="use a perspective camera")
    focal = float(camera.GetFocalLengthAttr().Get(time))
    h_ap = float(camera.GetHorizontalApertureAttr().Get(time))
    v_ap = float(camera.GetVerticalApertureAttr().Get(time))
    h_off = float(camera.GetHorizontalApertureOffsetAttr().Get(time))
    v_off = float(camera.GetVerticalApertureOffsetAttr().Get(time))
    near, far = (float(v) for v in camera.GetClippingRangeAttr().Get(time))
    if not (focal > 0 and h_ap > 0 and v_ap > 0):
        raise CelHairError(
            f"focalLength {focal:g} and apertures {h_ap:g} x {v_ap:g} must be > 0",
            **where,
            fix="author positive focalLength, horizontalAperture and verticalAperture",
        )
    if not (0 < near < far):
        raise CelHairError(
            f"clippingRange ({near:g}, {far:g}) must have 0 < near < far",
            **where,
            fix="author a clippingRange with 0 < near < far",
        )
    tan_x, tan_y = 0.5 * h_ap / focal, 0.5 * v_ap / focal
    aspect = width * pixel_aspect / height
    if tan_x / tan_y < aspect:  # expandAperture: grow the axis that is too small
        tan_x = tan_y * aspect
    else:
        tan_y = tan_x / aspect
    matrix = np.array(UsdGeom.XformCache(time).GetLocalToWorldTransform(prim), dtype=np.float64)
    axes = matrix[:3, :3]
    lengths = np.linalg.norm(axes, axis=1)
    if np.any(lengths < 1e-12):
        raise CelHairError("the camera's transform is degenerate", **where, fix="fix the camera's xformOps")
    right, up, back = (axes[i] / lengths[i] for i in range(3))
    # Near and far are along the view axis in camera units; scale by the transform.
    scale = float(lengths[2])
    return PinholeCamera(
        path=str(prim.GetPath()),
        origin=matrix[3, :3].copy(),
        right=right,
        up=up,
        back=back,
        tan_x=tan_x,
        tan_y=tan_y,
        offset_x=h_off / focal,
        offset_y=v_off / focal,
        near=near * scale,
        far=far * scale,
        camera_to_world=matrix,
    )
