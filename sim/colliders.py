"""Colliders: ``UsdGeom.Sphere`` and ``UsdGeom.Capsule`` prims with ``UsdPhysics.CollisionAPI``.

They move with their transforms; per frame each becomes world-space numbers in
metres (a sphere: centre and radius; a capsule: the two end points of its spine
and its radius), which the C++ integrators interpolate between frames like the
roots and use to push main masses out after every substep. Signed distances are
three-vrm's spring-bone collider distances: centre (or closest spine point)
distance minus the collider's and the object's radius.

Minimal USD::

    def Sphere "Skull" (prepend apiSchemas = ["PhysicsCollisionAPI"]) {
        double radius = 0.1
    }
    def Capsule "Shoulder" (prepend apiSchemas = ["PhysicsCollisionAPI"]) {
        uniform token axis = "X"
        double height = 0.3
        double radius = 0.06
    }
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pxr import Usd, UsdGeom, UsdPhysics

from celhair.xform import uniform_scale

_AXES = {"X": 0, "Y": 1, "Z": 2}


def sphere_distance(points: np.ndarray, centre, radius: float, object_radius: float = 0.0) -> np.ndarray:
    """Signed distance of objects at points (N, 3) with radius object_radius to a sphere."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return np.linalg.norm(points - np.asarray(centre, dtype=np.float64), axis=1) - radius - object_radius


def capsule_distance(points: np.ndarray, a, b, radius: float, object_radius: float = 0.0) -> np.ndarray:
    """Signed distance of objects at points (N, 3) to the capsule of spine a-b and radius."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    a = np.asarray(a, dtype=np.float64)
    ab = np.asarray(b, dtype=np.float64) - a
    denom = float(ab @ ab)
    u = np.clip((points - a) @ ab / denom, 0.0, 1.0) if denom > 0 else np.zeros(points.shape[0])
    closest = a + u[:, None] * ab
    return np.linalg.norm(points - closest, axis=1) - radius - object_radius


@dataclasses.dataclass
class ColliderTracks:
    """Collider shapes at each track time: spheres (F, 4 Ns), capsules (F, 7 Nc), metres."""

    paths: list[str]
    spheres: np.ndarray
    capsules: np.ndarray

    @property
    def empty(self) -> bool:
        return self.spheres.shape[1] == 0 and self.capsules.shape[1] == 0


def collider_prims(stage: Usd.Stage) -> tuple[list[Usd.Prim], list[Usd.Prim]]:
    """(spheres, capsules): Sphere and Capsule prims with an enabled CollisionAPI."""
    spheres, capsules = [], []
    for prim in stage.Traverse():
        if not prim.HasAPI(UsdPhysics.CollisionAPI):
            continue
        enabled = UsdPhysics.CollisionAPI(prim).GetCollisionEnabledAttr().Get()
        if enabled is False:
            continue
        if prim.IsA(UsdGeom.Sphere):
            spheres.append(prim)
        elif prim.IsA(UsdGeom.Capsule):
            capsules.append(prim)
    return spheres, capsules


def collider_tracks(
    stage: Usd.Stage, caches: list[UsdGeom.XformCache], times: list[Usd.TimeCode], meters_per_unit: float
) -> ColliderTracks:
    """Every collider's world shape at each of the times (one XformCache per time)."""
    spheres, capsules = collider_prims(stage)
    F = len(times)
    sph = np.zeros((F, 4 * len(spheres)))
    cap = np.zeros((F, 7 * len(capsules)))
    for f, (cache, time) in enumerate(zip(caches, times, strict=True)):
        for s, prim in enumerate(spheres):
            m = np.array(cache.GetLocalToWorldTransform(prim), dtype=np.float64)
            radius = float(UsdGeom.Sphere(prim).GetRadiusAttr().Get(time))
            sph[f, 4 * s : 4 * s + 3] = m[3, :3] * meters_per_unit
            sph[f, 4 * s + 3] = radius * uniform_scale(m) * meters_per_unit
        for c, prim in enumerate(capsules):
            capsule = UsdGeom.Capsule(prim)
            m = np.array(cache.GetLocalToWorldTransform(prim), dtype=np.float64)
            axis = np.zeros(3)
            axis[_AXES[str(capsule.GetAxisAttr().Get(time))]] = 0.5 * float(capsule.GetHeightAttr().Get(time))
            ends = np.stack([-axis, axis]) @ m[:3, :3] + m[3, :3]
            cap[f, 7 * c : 7 * c + 6] = ends.reshape(-1) * meters_per_unit
            cap[f, 7 * c + 6] = float(capsule.GetRadiusAttr().Get(time)) * uniform_scale(m) * meters_per_unit
    return ColliderTracks([str(p.GetPath()) for p in spheres + capsules], sph, cap)
