"""VRM spring-bone import on the real samples in ../shared/data/vrm."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdPhysics

from celhair.fileio import open_stage
from celhair.schemas.skeleton import read_skeletons
from tests.conftest import assert_stage_valid, run_cli
from tests.importers.hair_files import read_glb_json, write_glb

# ../shared/data/README.md: Godette's three bone groups.
GODETTE_GROUPS = {  # first root bone: (bones, stiffness, dragForce, colliders' radii)
    "FrontHair_Center_L": (4, 2.5, 0.4, [0.15, 1.0]),
    "Ribbon": (1, 2.0, 0.4, [0.10, 0.217]),
    "HairBall_L": (3, 4.0, 0.1, []),
}


def _prim_value(prim: Usd.Prim, name: str):
    return np.asarray(prim.GetAttribute(name).Get())


@pytest.fixture(scope="module")
def godette(shared_data, tmp_path_factory):
    out = tmp_path_factory.mktemp("godette") / "groom.usda"
    result = run_cli("import", shared_data / "vrm" / "Godette_vrm_v4.vrm", "-o", out)
    assert result.code == 0, result.err
    return out


def test_godette_spring_groups_and_parameters(godette, shared_data):
    assert_stage_valid(godette)
    stage = open_stage(godette)
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    skeletons = {sk.path.rsplit("/", 1)[1].split("_group")[0]: sk for sk in read_skeletons(stage)}
    assert set(skeletons) == set(GODETTE_GROUPS)
    for name, (bones, stiffness, drag, radii) in GODETTE_GROUPS.items():
        sk = skeletons[name]
        prim = stage.GetPrimAtPath(sk.path)
        assert sk.curve_count == bones
        np.testing.assert_allclose(
            _prim_value(prim, "primvars:celhair:spring:stiffness"), stiffness, rtol=1e-6
        )
        np.testing.assert_allclose(_prim_value(prim, "primvars:celhair:spring:dragForce"), drag, rtol=1e-6)
        np.testing.assert_allclose(_prim_value(prim, "primvars:celhair:spring:gravityPower"), 0.0)
        np.testing.assert_allclose(_prim_value(prim, "primvars:celhair:spring:hitRadius"), 0.02, rtol=1e-6)
        np.testing.assert_allclose(sk.radius, 0.02, rtol=1e-6)
        targets = prim.GetRelationship("celhair:spring:colliders").GetTargets()
        got = sorted(stage.GetPrimAtPath(t).GetAttribute("radius").Get() for t in targets)
        np.testing.assert_allclose(got, sorted(radii), rtol=1e-6)


def test_godette_chains_follow_the_node_hierarchy(godette, shared_data):
    """Each chain runs from its group's root bone to the bone's last descendant,
    at the world positions of those nodes (Godette's nodes only translate, so a
    world position is the sum of translations up the hierarchy)."""
    document = read_glb_json(shared_data / "vrm" / "Godette_vrm_v4.vrm")
    nodes = document["nodes"]
    parent = {k: i for i, n in enumerate(nodes) for k in n.get("children", [])}

    def world(i):
        p = np.zeros(3)
        while i is not None:
            p += nodes[i].get("translation", [0, 0, 0])
            i = parent.get(i)
        return p

    head = world(5)  # humanoid head bone
    turn = np.array([-1.0, 1.0, -1.0])  # VRM 0.x faces -Z; imported facing +Z like VRM 1.0
    stage = open_stage(godette)
    skeletons = {sk.path.rsplit("/", 1)[1].split("_group")[0]: sk for sk in read_skeletons(stage)}
    groups = document["extensions"]["VRM"]["secondaryAnimation"]["boneGroups"]
    for group in groups:
        sk = skeletons[nodes[group["bones"][0]]["name"]]
        expected = []
        for bone in group["bones"]:
            chain = [bone]
            while nodes[chain[-1]].get("children"):
                chain.append(nodes[chain[-1]]["children"][0])
            expected.append(np.array([(world(i) - head) * turn for i in chain]))
        assert list(sk.counts) == [len(c) for c in expected] == [2] * len(group["bones"])
        np.testing.assert_allclose(sk.points, np.concatenate(expected), atol=1e-6)
        lengths = np.linalg.norm(sk.points[1::2] - sk.points[0::2], axis=1)
        bone_lengths = [np.linalg.norm(nodes[nodes[b]["children"][0]]["translation"]) for b in group["bones"]]
        np.testing.assert_allclose(lengths, bone_lengths, rtol=1e-6)


def test_godette_four_collider_spheres_with_collision(godette):
    stage = open_stage(godette)
    spheres = [p for p in stage.Traverse() if p.IsA(UsdGeom.Sphere) and "Colliders" in str(p.GetPath())]
    assert len(spheres) == 4
    radii = sorted(UsdGeom.Sphere(p).GetRadiusAttr().Get() for p in spheres)
    np.testing.assert_allclose(radii, [0.10, 0.15, 0.217, 1.0], rtol=1e-6)
    for p in spheres:
        assert p.HasAPI(UsdPhysics.CollisionAPI)
        assert str(p.GetPath()).startswith("/Character/Head/")


def test_three_vrm_sphere_collider_chain(shared_data, tmp_path):
    out = tmp_path / "groom.usda"
    result = run_cli(
        "import", shared_data / "vrm" / "three-vrm-springbone" / "sphere-collider.gltf", "-o", out
    )
    assert result.code == 0, result.err
    assert_stage_valid(out)
    stage = open_stage(out)
    (sk,) = read_skeletons(stage)
    assert list(sk.counts) == [5]
    # Spring A at y = 2 with scale 0.25 over children each at y -2: 2, 1.5, 1, 0.5, 0 (glTF Y up).
    np.testing.assert_allclose(sk.points, [[0, y, 0] for y in (2, 1.5, 1, 0.5, 0)], atol=1e-6)
    np.testing.assert_allclose(sk.world_points()[:, 2], [2, 1.5, 1, 0.5, 0], atol=1e-6)  # Z up after import
    np.testing.assert_allclose(sk.radius, 0.25)
    prim = stage.GetPrimAtPath(sk.path)
    np.testing.assert_allclose(_prim_value(prim, "primvars:celhair:spring:stiffness"), 1.0)
    np.testing.assert_allclose(_prim_value(prim, "primvars:celhair:spring:dragForce"), 0.4, rtol=1e-6)
    (target,) = prim.GetRelationship("celhair:spring:colliders").GetTargets()
    sphere = UsdGeom.Sphere(stage.GetPrimAtPath(target))
    assert sphere.GetRadiusAttr().Get() == 0.5
    centre = (
        UsdGeom.Xformable(sphere).ComputeLocalToWorldTransform(Usd.TimeCode.Default()).ExtractTranslation()
    )
    np.testing.assert_allclose(list(centre), [0.75, 0.0, 1.0], atol=1e-9)  # glTF (0.75, 1, 0), Z up
    assert sphere.GetPrim().HasAPI(UsdPhysics.CollisionAPI)


def test_capsule_collider_from_vrm1(shared_data, tmp_path):
    document = read_glb_json_from_gltf(shared_data / "vrm" / "three-vrm-springbone" / "sphere-collider.gltf")
    document["extensions"]["VRMC_springBone"]["colliders"][0]["shape"] = {
        "capsule": {"offset": [-1.0, 0.0, 0.0], "tail": [1.0, 1.0, 1.0], "radius": 1.0}
    }
    document.pop("buffers")
    src = write_glb(tmp_path / "capsule.glb", document)
    out = tmp_path / "groom.usda"
    assert run_cli("import", src, "-o", out, "--up", "y").code == 0
    assert_stage_valid(out)
    stage = open_stage(out)
    (capsule,) = [UsdGeom.Capsule(p) for p in stage.Traverse() if p.IsA(UsdGeom.Capsule)]
    # Collider node: translation (0.75, 1, 0), scale 0.5: offset -> (0.25, 1, 0), tail -> (1.25, 1.5, 0.5).
    a, b = np.array([0.25, 1.0, 0.0]), np.array([1.25, 1.5, 0.5])
    assert capsule.GetHeightAttr().Get() == pytest.approx(np.linalg.norm(b - a))
    assert capsule.GetRadiusAttr().Get() == 1.0
    m = np.array(UsdGeom.Xformable(capsule).ComputeLocalToWorldTransform(Usd.TimeCode.Default()))
    h = np.linalg.norm(b - a) / 2
    np.testing.assert_allclose(np.array([0, 0, -h, 1]) @ m, [*a, 1], atol=1e-9)
    np.testing.assert_allclose(np.array([0, 0, h, 1]) @ m, [*b, 1], atol=1e-9)


def read_glb_json_from_gltf(path):
    import json

    return json.loads(path.read_text())


def test_vrm_without_spring_bones_is_one_line_exit_2(shared_data, tmp_path):
    document = read_glb_json(shared_data / "vrm" / "Godette_vrm_v4.vrm")
    del document["extensions"]["VRM"]["secondaryAnimation"]
    src = write_glb(tmp_path / "nosprings.vrm", document)
    out = tmp_path / "groom.usda"
    result = run_cli("import", src, "-o", out)
    assert result.code == 2
    lines = result.err.strip().splitlines()
    assert len(lines) == 1 and "without spring bones" in lines[0] and str(src) in lines[0]
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["nosprings.vrm"]


def test_vrm_resampled_chain_keeps_spring_parameters(shared_data, tmp_path):
    out = tmp_path / "groom.usda"
    src = shared_data / "vrm" / "three-vrm-springbone" / "sphere-collider.gltf"
    assert run_cli("import", src, "-o", out, "--nodes", "9", "--radius", "0.1").code == 0
    assert_stage_valid(out)
    stage = open_stage(out)
    (sk,) = read_skeletons(stage)
    np.testing.assert_allclose(sk.points[:, 1], np.linspace(2, 0, 9), atol=1e-6)
    np.testing.assert_allclose(sk.radius, 0.1)
    stiffness = _prim_value(stage.GetPrimAtPath(sk.path), "primvars:celhair:spring:stiffness")
    assert stiffness.shape == (9,)
