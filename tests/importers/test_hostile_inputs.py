"""Hostile VRM/glTF JSON and strand-file headers: every case is one line naming the
file, exit status 2, nothing written (mutations of the real samples in ../shared/data)."""

from __future__ import annotations

import copy
import json
import struct

import pytest

from tests.conftest import run_cli
from tests.importers.hair_files import read_glb_json, write_glb


def _nodes(doc):
    return doc["nodes"]


def _vrm0_groups(doc):
    return doc["extensions"]["VRM"]["secondaryAnimation"]["boneGroups"]


def _springs(doc):
    return doc["extensions"]["VRMC_springBone"]["springs"]


def _set(getter, key, value):
    def mutate(doc):
        getter(doc)[key] = value

    return mutate


def _first(getter):
    return lambda doc: getter(doc)[0]


def _self_child(doc):
    # a bone-group root that is its own child: the chain walk used to loop forever
    root = _vrm0_groups(doc)[0]["bones"][0]
    doc["nodes"][root].setdefault("children", []).append(root)


def _two_node_cycle(doc):
    joints = _springs(doc)[0]["joints"]
    a, b = joints[0]["node"], joints[1]["node"]
    doc["nodes"][b]["children"] = [a]


def _repeated_joint(doc):
    joints = _springs(doc)[0]["joints"]
    joints.append(dict(joints[0]))


VRM0_CASES = {
    "children a string": _set(lambda d: _nodes(d)[1], "children", "2"),
    "children a float": _set(lambda d: _nodes(d)[1], "children", 2.5),
    "child a float": _set(lambda d: _nodes(d)[1], "children", [2.0]),
    "child null": _set(lambda d: _nodes(d)[1], "children", [None]),
    "child out of range": _set(lambda d: _nodes(d)[1], "children", [10**9]),
    "15-value matrix": _set(lambda d: _nodes(d)[1], "matrix", [1.0] * 15),
    "strings in translation": _set(lambda d: _nodes(d)[1], "translation", ["0", "1", "2"]),
    "3-value rotation": _set(lambda d: _nodes(d)[1], "rotation", [0.0, 0.0, 0.0]),
    "huge translation": _set(lambda d: _nodes(d)[1], "translation", [1e308, 1e308, 1e308]),
    "nodes a dict": lambda d: d.__setitem__("nodes", {"0": {}}),
    "a null node": lambda d: d["nodes"].__setitem__(0, None),
    "extension VRM a list": lambda d: d["extensions"].__setitem__("VRM", []),
    "boneGroups an object": lambda d: d["extensions"]["VRM"]["secondaryAnimation"].__setitem__(
        "boneGroups", {}
    ),
    "a null bone group": lambda d: _vrm0_groups(d).__setitem__(0, None),
    "bones null entry": _set(_first(_vrm0_groups), "bones", [None]),
    "string hitRadius": _set(_first(_vrm0_groups), "hitRadius", "0.02"),
    "string stiffness": _set(_first(_vrm0_groups), "stiffiness", "stiff"),
    "gravityDir a string": _set(_first(_vrm0_groups), "gravityDir", "down"),
    "node its own child": _self_child,
}

VRM1_CASES = {
    "two-node cycle": _two_node_cycle,
    "a joint twice": _repeated_joint,
    "null joints": _set(_first(_springs), "joints", [None]),
    "springs null entry": lambda d: _springs(d).__setitem__(0, None),
    "string joint radius": lambda d: _springs(d)[0]["joints"][0].__setitem__("hitRadius", "big"),
    "collider shape a list": lambda d: d["extensions"]["VRMC_springBone"]["colliders"][0].__setitem__(
        "shape", []
    ),
    "sphere a number": lambda d: d["extensions"]["VRMC_springBone"]["colliders"][0].__setitem__(
        "shape", {"sphere": 3}
    ),
}


def _assert_refused(path, out, before):
    result = run_cli("import", path, "-o", out)
    lines = result.err.strip().splitlines()
    assert result.code == 2, result
    assert len(lines) == 1 and str(path) in lines[0] and "Traceback" not in result.err, result.err
    assert not out.exists()
    assert path.read_bytes() == before
    return lines[0]


@pytest.mark.parametrize("case", sorted(VRM0_CASES))
def test_hostile_vrm0_json_is_one_line(shared_data, tmp_path, case):
    doc = read_glb_json(shared_data / "vrm" / "Godette_vrm_v4.vrm")
    VRM0_CASES[case](doc)
    path = write_glb(tmp_path / "hostile.vrm", doc)
    _assert_refused(path, tmp_path / "groom.usda", path.read_bytes())


@pytest.mark.parametrize("case", sorted(VRM1_CASES))
def test_hostile_vrm1_json_is_one_line(shared_data, tmp_path, case):
    doc = json.loads((shared_data / "vrm" / "three-vrm-springbone" / "sphere-collider.gltf").read_text())
    original = copy.deepcopy(doc)
    VRM1_CASES[case](doc)
    assert doc != original
    path = tmp_path / "hostile.gltf"
    path.write_text(json.dumps(doc))
    _assert_refused(path, tmp_path / "groom.usda", path.read_bytes())


def test_infinite_stiffness_is_refused(shared_data, tmp_path):
    text = (shared_data / "vrm" / "three-vrm-springbone" / "sphere-collider.gltf").read_text()
    assert '"stiffness": 1.0' in text
    path = tmp_path / "infinite.gltf"
    path.write_text(text.replace('"stiffness": 1.0', '"stiffness": Infinity', 1))
    line = _assert_refused(path, tmp_path / "groom.usda", path.read_bytes())
    assert "Infinity" in line


def test_json_nested_200000_deep_is_refused(tmp_path):
    path = tmp_path / "deep.gltf"
    path.write_text('{"asset": {"version": "2.0"}, "nodes": ' + "[" * 200_000 + "]" * 200_000 + "}")
    line = _assert_refused(path, tmp_path / "groom.usda", path.read_bytes())
    assert "nested" in line


def test_the_unmutated_samples_still_import(shared_data, tmp_path):
    for sample in ("Godette_vrm_v4.vrm", "three-vrm-springbone/sphere-collider.gltf"):
        result = run_cli("import", shared_data / "vrm" / sample, "-o", tmp_path / "groom.usda")
        assert result.code == 0, result.err


def _hair_header(strands: int, points: int, flags: int, default_segments: int = 0) -> bytes:
    header = b"HAIR" + struct.pack("<IIII", strands, points, flags, default_segments)
    header += struct.pack("<ff", 0.1, 0.0) + struct.pack("<fff", 1.0, 1.0, 1.0)
    return header + b"\0" * 88


def test_hair_claiming_4_billion_strands_is_refused_before_allocating(tmp_path):
    """128 bytes claiming 2**32 - 1 strands and no segments array used to allocate
    32 GiB of counts; now the counts are checked against the header first."""
    path = tmp_path / "claims.hair"
    path.write_bytes(_hair_header(2**32 - 1, 0, 2))
    line = _assert_refused(path, tmp_path / "groom.usda", path.read_bytes())
    assert "4294967295 strands" in line


def test_hair_segments_disagreeing_with_points_is_refused(tmp_path):
    path = tmp_path / "segments.hair"
    path.write_bytes(_hair_header(2, 4, 3) + struct.pack("<HH", 60000, 60000) + b"\0" * 48)
    line = _assert_refused(path, tmp_path / "groom.usda", path.read_bytes())
    assert "segments array gives 120002" in line


def test_coordinates_near_float32_max_are_refused(tmp_path):
    """±3e38 is a float32, but the spacing radius it implies is not."""
    points = struct.pack("<6f", -3e38, -3e38, -3e38, 3e38, 3e38, 3e38)
    path = tmp_path / "huge.hair"
    path.write_bytes(_hair_header(1, 2, 3) + struct.pack("<H", 1) + points)
    line = _assert_refused(path, tmp_path / "groom.usda", path.read_bytes())
    assert "float32" in line
