"""``celhair example character``: the stages validate and ``celhair info`` describes
them; the style has its named prims and >= 200 skeletons, roots on the cranium and
no spline point inside it, mirror symmetry, separated pointed bang tips; colliders,
dynamics, the turn-and-nod animation, both cameras and the 16:9 render settings."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdPhysics, UsdRender

from celhair._core.procedurals import iso_fraction
from celhair.examples import character, write_example
from celhair.fileio import open_stage
from celhair.procedurals.cook import cook_curves_frame
from celhair.procedurals.field import Field
from celhair.schemas.skeleton import read_skeletons
from celhair.sim.colliders import collider_prims
from tests.conftest import assert_stage_valid, run_cli

HAIR = "/Character/Head/Hair"


@pytest.fixture(scope="module")
def character_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("character")
    write_example("character", out)
    return out


@pytest.fixture(scope="module")
def style():
    return {sk.path.rsplit("/", 1)[1]: sk for sk in character.hairstyle()}


def test_stages_validate_and_info_describes_every_prim(character_dir, tmp_path):
    for name in ("groom.usda", "shot.usda"):
        assert_stage_valid(character_dir / name)
    res = run_cli("info", character_dir / "shot.usda", "--json", tmp_path / "info.json")
    assert res.code == 0, res.err
    for name in character.PRIM_NAMES:
        assert f"{HAIR}/{name}:" in res.out
    info = json.loads((tmp_path / "info.json").read_text())
    assert info["curves"] >= 200


def test_named_prims_hold_at_least_200_skeletons(character_dir):
    stage = open_stage(character_dir / "groom.usda")
    found = {sk.path.rsplit("/", 1)[1]: sk for sk in read_skeletons(stage)}
    assert set(found) == set(character.PRIM_NAMES)
    assert sum(sk.curve_count for sk in found.values()) >= 200


def test_roots_on_the_cranium_and_no_spline_point_inside_it(style):
    for sk in style.values():
        roots = sk.points[np.r_[0, np.cumsum(sk.counts)[:-1]]]
        np.testing.assert_allclose(character.cranium_value(roots), 1.0, atol=1e-9, err_msg=sk.path)
        # The interpolated skeletons (16 samples a span), not only the nodes.
        curves = cook_curves_frame(Field([sk]), samples=16)
        inside = character.cranium_value(curves.points) < 1.0 - 1e-5
        assert not inside.any(), f"{sk.path}: {inside.sum()} spline points inside the cranium"


def test_head_mesh_lies_inside_the_cranium(character_dir):
    stage = open_stage(character_dir / "groom.usda")
    points = np.array(UsdGeom.Mesh(stage.GetPrimAtPath(character.FACE)).GetPointsAttr().Get())
    assert character.cranium_value(points).max() <= 1.0 + 1e-6


def _rows(points: np.ndarray) -> set:
    return {tuple(r) for r in np.round(points, 9)}


def test_style_is_mirror_symmetric(style):
    mirror = np.array([-1.0, 1.0, 1.0])
    np.testing.assert_allclose(style["SideRight"].points, style["SideLeft"].points * mirror)
    for name in ("Bangs", "Back", "TwinTails", "Ahoge"):
        points = style[name].points
        assert _rows(points * mirror) == _rows(points), name
    assert not np.allclose(style["SideLeft"].points[:, 0], 0.0)


def test_bang_tips_are_pointed_and_separated(style):
    sk = style["Bangs"]
    nodes = sk.points.reshape(-1, character.NODES, 3)
    per_wisp = len(character.WISP_PATTERN)
    tips = nodes[:, -1].reshape(-1, per_wisp, 3)
    # Pointed: every skeleton of a wisp ends at one point, thinner than at its middle.
    np.testing.assert_allclose(tips, np.broadcast_to(tips[:, :1], tips.shape), atol=1e-9)
    radius = sk.radius.reshape(-1, character.NODES)
    assert (radius[:, -1] < 0.5 * radius[:, character.NODES // 2]).all()
    # Separated: the field is below the threshold halfway between neighbouring tips.
    centres = tips[:, 0]
    order = np.argsort(np.arctan2(centres[:, 0], -centres[:, 1]))
    centres = centres[order]
    mids = 0.5 * (centres[1:] + centres[:-1])
    field = Field([sk])
    assert (field.value(mids) < 0.0).all()
    gaps = np.linalg.norm(np.diff(centres, axis=0), axis=1)
    iso = radius[0, -1] * iso_fraction(np.ones(1), sk.threshold)[0]
    assert (gaps > 2.0 * iso).all()


def test_colliders_for_head_neck_and_shoulders(character_dir):
    stage = open_stage(character_dir / "shot.usda")
    spheres, capsules = collider_prims(stage)
    paths = {str(p.GetPath()) for p in spheres + capsules}
    assert paths == {"/Character/Head/Skull", character.NECK_COLLIDER, character.SHOULDER_COLLIDER}
    for prim in spheres + capsules:
        assert prim.HasAPI(UsdPhysics.CollisionAPI)
        # Colliders are guides; the meshes are what renders show.
        assert UsdGeom.Imageable(prim).ComputePurpose() == UsdGeom.Tokens.guide
    # No skeleton node starts inside a collider (else the first substep would push it).
    skull = UsdGeom.Sphere(spheres[0]).GetRadiusAttr().Get()
    for sk in character.hairstyle():
        assert (np.linalg.norm(sk.points, axis=1) > skull).all(), sk.path


def test_dynamics_authored_on_every_hair_prim(character_dir):
    stage = open_stage(character_dir / "groom.usda")
    for name, values in character.DYNAMICS.items():
        prim = stage.GetPrimAtPath(f"{HAIR}/{name}")
        assert "CelHairDynamicsAPI" in prim.GetAppliedSchemas()
        assert prim.GetAttribute("celhair:dynamics:balanceRestLengths").Get() is True
        assert prim.GetAttribute("celhair:dynamics:rootedNodes").Get() == values["rootedNodes"]


def test_shot_turns_and_nods_with_two_cameras_at_16_by_9(character_dir):
    stage = open_stage(character_dir / "shot.usda")
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1.0, 49.0)
    head = UsdGeom.Xformable(stage.GetPrimAtPath("/Character/Head"))
    rotate = next(op for op in head.GetOrderedXformOps() if op.GetOpName() == "xformOp:rotateXYZ")
    angles = np.array([rotate.Get(Usd.TimeCode(f)) for f in range(1, 50)])
    assert np.abs(angles[:, 0]).max() >= 5.0  # nod about X
    assert np.abs(angles[:, 2]).max() >= 15.0  # turn about Z
    settings = UsdRender.Settings(stage.GetPrimAtPath("/Render/Settings"))
    assert tuple(settings.GetResolutionAttr().Get()) == (1280, 720)
    for path in ("/Cameras/Main", character.THREE_QUARTER):
        camera = UsdGeom.Camera(stage.GetPrimAtPath(path))
        aperture = camera.GetHorizontalApertureAttr().Get() / camera.GetVerticalApertureAttr().Get()
        assert aperture == pytest.approx(16 / 9)
    lights = [p for p in stage.Traverse() if p.GetTypeName() == "DistantLight"]
    assert lights


def test_style_keeps_its_shape_under_gravity_and_sags_without_balancing(character_dir):
    """With a still head (the groom alone), balanced rest lengths hold every prim's
    authored pose; without the balance the same parameters let the hair sag."""
    from celhair.sim.simulation import Simulation

    stage = open_stage(character_dir / "groom.usda")
    balanced = Simulation(stage, 0, 2).run().points
    sagged = Simulation(stage, 0, 2, overrides={"balance_rest_lengths": False}).run().points
    for name in character.PRIM_NAMES:
        path = f"{HAIR}/{name}"
        still = np.linalg.norm(balanced[path] - balanced[path][0], axis=2).max()
        assert still < 1e-4, f"{path} moved {still:.2e} m with a still head"
    tail = f"{HAIR}/TwinTails"
    assert np.linalg.norm(sagged[tail] - sagged[tail][0], axis=2).max() > 1e-3


def _wisps_by_azimuth(sk) -> np.ndarray:
    """(wisps, skeletons, nodes, 3) of a prim, wisps ordered around the head."""
    nodes = sk.points.reshape(-1, len(character.WISP_PATTERN), character.NODES, 3)
    roots = nodes[:, 0, 0]
    mean = roots[:, :2].mean(axis=0)
    mean /= np.linalg.norm(mean)
    azimuth = np.arctan2(roots[:, 0] * mean[1] - roots[:, 1] * mean[0], roots[:, :2] @ mean)
    return nodes[np.argsort(azimuth)]


@pytest.mark.parametrize("name", ["SideLeft", "SideRight", "Back"])
def test_side_and_back_locks_merge_into_few_large_locks_that_split_at_the_tips(style, name):
    """Over the middle of the hang, the field is above the threshold halfway between
    every skeleton and its nearest neighbour, and between the nearest skeletons of
    neighbouring wisps (one lock); at the last node neighbouring wisps part."""
    sk = style[name]
    field = Field([sk])
    wisps = _wisps_by_azimuth(sk)
    for k in range(3, character.NODES - 2):
        mid = wisps[:, :, k].reshape(-1, 3)
        d = np.linalg.norm(mid[:, None] - mid[None], axis=2)
        np.fill_diagonal(d, np.inf)
        assert (field.value(0.5 * (mid + mid[d.argmin(axis=1)])) > 0.0).all(), f"{name} node {k}"
    for k, merged in [(k, True) for k in range(3, character.NODES - 2)] + [(character.NODES - 1, False)]:
        for a, b in zip(wisps[:-1, :, k], wisps[1:, :, k], strict=True):
            d = np.linalg.norm(a[:, None] - b[None], axis=2)
            i, j = np.unravel_index(np.argmin(d), d.shape)
            value = field.value(0.5 * (a[i] + b[j])[None])[0]
            assert (value > 0.0) == merged, f"{name} node {k}: field {value:+.3f} between wisps"
