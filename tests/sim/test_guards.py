"""The simulator's guards on hostile shots: absurd head motion, bad colliders and a
NaN head transform are one-line errors naming the prim, and validate flags them."""

from __future__ import annotations

import math

import pytest
from pxr import Gf, UsdGeom

from celhair.errors import CelHairError
from celhair.schemas.validators import validate_stage
from celhair.sim.simulation import Simulation
from tests.sim.shots import HEAD, make_shot, tail_skeletons


def _jump(metres: float):
    def path(t: float):
        return (metres * round(t * 24), 0.0, 1.55), (0.0, 0.0, 0.0)  # a jump every frame

    return path


@pytest.mark.parametrize("metres", [100.0, 1e6])
def test_absurd_head_motion_is_stopped_by_the_stretch_guard(metres):
    stage = make_shot(tail_skeletons(1), last_frame=4, head=_jump(metres))
    with pytest.raises(CelHairError, match="stretched") as err:
        Simulation(stage, 0, 4).run()
    assert "/Character/Head/Hair/Tail" in str(err.value) and "\n" not in str(err.value)


def test_ordinary_motion_passes_the_stretch_guard():
    from tests.sim.shots import sway

    stage = make_shot(tail_skeletons(1), last_frame=12, head=sway())
    Simulation(stage, 0, 12).run()


@pytest.mark.parametrize("radius", [math.nan, -0.05, 0.0])
def test_bad_collider_radius_is_refused_and_flagged(radius):
    stage = make_shot(tail_skeletons(1), last_frame=2, spheres={"Skull": 0.1})
    sphere = next(p for p in stage.Traverse() if p.IsA(UsdGeom.Sphere))
    UsdGeom.Sphere(sphere).GetRadiusAttr().Set(radius)
    with pytest.raises(CelHairError, match="radius") as err:
        Simulation(stage, 0, 2)
    assert str(sphere.GetPath()) in str(err.value)
    assert any(f.severity == "error" and "radius" in f.message for f in validate_stage(stage))


def test_nan_head_transform_is_named_not_called_a_blow_up():
    stage = make_shot(tail_skeletons(1), last_frame=3)
    head = UsdGeom.Xformable(stage.GetPrimAtPath(HEAD))
    op = head.GetOrderedXformOps()[0]
    op.GetAttr().Set(Gf.Vec3d(math.nan, 0.0, 1.55), 2.0)
    with pytest.raises(CelHairError, match="not finite at frame 2") as err:
        Simulation(stage, 0, 3)
    assert "blew up" not in str(err.value)
    assert any(f.severity == "error" and "not finite" in f.message for f in validate_stage(stage))


def test_coincident_neighbouring_nodes_are_refused_by_the_simulator():
    """The field evaluates them (test_spline), but a zero-length spring has no direction."""
    import numpy as np

    from celhair.schemas.skeleton import Skeletons

    sk = tail_skeletons(1)
    points = sk.points.copy()
    points[3] = points[2]
    stage = make_shot(Skeletons(sk.path, points, sk.counts, sk.radius, sk.weight, sk.threshold), last_frame=2)
    with pytest.raises(CelHairError, match="coincident neighbouring nodes"):
        Simulation(stage, 0, 2)
    assert np.isfinite(points).all()
