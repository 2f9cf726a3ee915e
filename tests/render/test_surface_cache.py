"""read_scene's surface cache: a stage read again (the editor after a hair edit) reuses
each mesh's world geometry while what it is made of is unchanged, and never returns
stale geometry when its values or transform change."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, Vt

from celhair.examples import write_example
from celhair.fileio import open_stage
from celhair.render.scene import read_scene

SIZE = (64, 36)
FACE = "/Character/Head/Face"  # a Mesh under the animated head


def _pieces(scene):
    return {s.prim: s for s in scene.surfaces}


def _same_as_fresh(stage, time, path, cached):
    fresh = _pieces(read_scene(stage, time, file=path, resolution=SIZE))
    assert fresh.keys() == cached.keys()
    for prim, piece in cached.items():
        for name in ("vertices", "triangles", "material", "ids", "normals"):
            a, b = getattr(piece, name), getattr(fresh[prim], name)
            assert (a is None and b is None) or np.array_equal(a, b), (prim, name)


@pytest.fixture(scope="module")
def character(tmp_path_factory) -> str:
    folder = tmp_path_factory.mktemp("character")
    write_example("character", folder)
    return str(folder / "shot.usda")


def test_a_second_read_reuses_every_surface_and_equals_an_uncached_read(character):
    shot = character
    stage = open_stage(shot)
    cache: dict = {}
    first = _pieces(read_scene(stage, 1.0, file=shot, resolution=SIZE, surface_cache=cache))
    assert len(first) >= 2 and len(cache) == len(first)
    again = _pieces(read_scene(stage, 1.0, file=shot, resolution=SIZE, surface_cache=cache))
    for prim, piece in again.items():
        assert piece.vertices is first[prim].vertices  # not tessellated again
    _same_as_fresh(stage, 1.0, shot, again)


def test_changed_points_transform_or_time_are_read_afresh(character):
    shot = character
    stage = open_stage(shot)
    cache: dict = {}
    before = _pieces(read_scene(stage, 1.0, file=shot, resolution=SIZE, surface_cache=cache))
    stage.SetEditTarget(Usd.EditTarget(stage.GetSessionLayer()))
    points = UsdGeom.Mesh(stage.GetPrimAtPath(FACE)).GetPointsAttr()
    points.Set(Vt.Vec3fArray.FromNumpy(np.asarray(points.Get(), np.float32) * 1.1))
    grown = _pieces(read_scene(stage, 1.0, file=shot, resolution=SIZE, surface_cache=cache))
    assert not np.array_equal(grown[FACE].vertices, before[FACE].vertices)
    _same_as_fresh(stage, 1.0, shot, grown)
    UsdGeom.Xformable(stage.GetPrimAtPath(FACE)).AddTranslateOp(opSuffix="nudge").Set(Gf.Vec3d(0, 0, 0.01))
    moved = _pieces(read_scene(stage, 1.0, file=shot, resolution=SIZE, surface_cache=cache))
    assert not np.array_equal(moved[FACE].vertices, grown[FACE].vertices)
    _same_as_fresh(stage, 1.0, shot, moved)
    later = _pieces(read_scene(stage, 12.0, file=shot, resolution=SIZE, surface_cache=cache))
    _same_as_fresh(stage, 12.0, shot, later)  # the head turns: its meshes at that time
    assert len(cache) == len(later)  # entries no longer read are dropped
