"""VRM spring-bone chains and colliders, from VRM 0.x and VRM 1.0.

Sources
-------
VRM 0.x
    ``extensions.VRM.secondaryAnimation``: ``boneGroups`` (``bones`` = chain root
    nodes, ``stiffiness`` [sic], ``gravityPower``, ``gravityDir`` {x, y, z},
    ``dragForce``, ``hitRadius``, ``colliderGroups``) and ``colliderGroups``
    (``node``, ``colliders`` of {``offset``, ``radius``}). As three-vrm does,
    collider offsets have z negated (VRM 0.x stores them in Unity's frame), and
    a VRM 0.x avatar faces -Z, so it is turned 180 degrees about Y to face +Z
    like VRM 1.0.
VRM 1.0
    ``extensions.VRMC_springBone``: ``springs`` of ``joints`` (node,
    ``hitRadius``, ``stiffness``, ``gravityPower``, ``gravityDir`` [x, y, z],
    ``dragForce``; the last joint is the tail), ``colliders`` (node, shape
    ``sphere`` {offset, radius} or ``capsule`` {offset, radius, tail}) and
    ``colliderGroups``. Extended colliders (planes, inside spheres) are read as
    their base shape, which is what the specification asks of readers without the
    extension; colliders of radius 0 are skipped.

Each chain (a root bone down to its last descendant; at a branch every further
child starts a chain of its own from the branching bone; in VRM 1.0 one
spring's joint list) becomes one skeleton curve; each spring group (VRM 0.x
bone group, VRM 1.0 spring) becomes one skeleton prim. Node radius is the
joint's ``hitRadius`` (``--radius`` overrides; 0 falls back to a tenth of the
mean joint spacing). Radii are not scaled by node scale, as in three-vrm.

Spring parameters on the skeleton prim (custom, per node, vertex interpolation)
and how the simulator's dynamics schema takes them
(``CelHairDynamicsAPI``, defined by the simulation area)::

    primvars:celhair:spring:stiffness     float[]   VRM stiffness (0.x "stiffiness"): pull back
                                                    to the rest direction, VRM units (1/s^2 scale)
                                                    -> bending stiffness of the node's springs
    primvars:celhair:spring:dragForce     float[]   VRM dragForce in [0, 1]: share of velocity
                                                    lost per step -> velocity damping
    primvars:celhair:spring:gravityPower  float[]   VRM gravityPower: gravity multiplier
                                                    -> external force scale
    primvars:celhair:spring:gravityDir    vector3f[] VRM gravityDir, prim-local -> force direction
    primvars:celhair:spring:hitRadius     float[]   VRM hitRadius, stage units
                                                    -> collision radius of the node
    rel celhair:spring:colliders                    the collider prims the chain collides with
    uniform string celhair:spring:source            "VRM 0.x boneGroups[i]" or "VRM 1.0 springs[i]"

Minimal USD of one imported chain::

    def BasisCurves "FrontHair" (prepend apiSchemas = ["CelHairBlobbyAPI"]) {
        int[] curveVertexCounts = [2]
        point3f[] points = [(0.06, 0.33, -0.13), (0.06, 0.26, -0.16)]
        float[] primvars:celhair:radius = [0.02, 0.02] (interpolation = "vertex")
        custom float[] primvars:celhair:spring:stiffness = [2.5, 2.5] (interpolation = "vertex")
        custom rel celhair:spring:colliders = </Character/Head/Colliders/head_Armature_0>
    }
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from celhair.errors import CelHairError
from celhair.importers.gltf import NodeTree
from celhair.importers.strands import Strands
from celhair.json_values import items, number, obj, objects, text, xyz

SPRING_PARAMETERS = ("stiffness", "dragForce", "gravityPower", "hitRadius")
# VRM 1.0 defaults (VRMC_springBone-1.0 schema).
DEFAULTS = {
    "stiffness": 1.0,
    "dragForce": 0.5,
    "gravityPower": 0.0,
    "hitRadius": 0.0,
    "gravityDir": (0.0, -1.0, 0.0),
}
TURN_VRM0 = np.diag([-1.0, 1.0, -1.0])  # 180 degrees about Y, row vectors


@dataclasses.dataclass
class Collider:
    """A sphere (``tail`` None) or capsule collider, in the source's world frame."""

    name: str
    centre: np.ndarray
    radius: float
    tail: np.ndarray | None = None


@dataclasses.dataclass
class SpringGroup:
    """One spring group: its chains as strands (with per-node spring parameters)
    and the indices of the colliders it collides with."""

    name: str
    source: str
    strands: Strands
    colliders: list[int]


@dataclasses.dataclass
class SpringRig:
    """Everything a VRM contributes: spring groups, colliders, the head position
    (world, source frame) and the version read."""

    version: str
    groups: list[SpringGroup]
    colliders: list[Collider]
    head: np.ndarray


def _chains(tree: NodeTree, root: int) -> list[list[int]]:
    """Root-to-leaf node paths; at a branch the first child continues the chain
    and each other child starts one from the branching node."""
    out: list[list[int]] = []
    stack = [[root]]
    while stack:
        chain = stack.pop()
        node = chain[-1]
        while tree.children[node]:
            first, *others = tree.children[node]
            stack.extend([node, k] for k in reversed(others))
            chain.append(first)
            node = first
        out.append(chain)
    return out


def _strands(tree: NodeTree, chains: list[list[int]], params: list[list[dict]], turn: np.ndarray) -> Strands:
    nodes = [n for chain in chains for n in chain]
    flat = [p for chain in params for p in chain]
    points = tree.world[nodes, 3, :3] @ turn
    attributes = {name: np.array([float(p[name]) for p in flat]) for name in SPRING_PARAMETERS}
    attributes["gravityDir"] = (
        np.array([p["gravityDir"] for p in flat], dtype=np.float64).reshape(-1, 3) @ turn
    )
    # A joint without a hitRadius gets a tenth of its chain's mean joint spacing.
    counts = np.array([len(c) for c in chains])
    strands = Strands(points, counts, attributes, [tree.names[c[0]] for c in chains])
    radius = strands.attributes["hitRadius"]
    if (radius <= 0).any():
        spacing = strands.lengths() / np.maximum(counts - 1, 1)
        fallback = np.repeat(np.where(spacing > 0, 0.1 * spacing, 0.01), counts)
        strands.attributes["hitRadius"] = np.where(radius > 0, radius, fallback)
    strands.attributes["radius"] = strands.attributes["hitRadius"].copy()
    return strands


def _vrm0(document: dict, tree: NodeTree, file: Path) -> SpringRig:
    vrm = obj(obj(document.get("extensions"), "extensions", file).get("VRM"), "extensions.VRM", file)
    where = "extensions.VRM.secondaryAnimation"
    secondary = obj(vrm.get("secondaryAnimation"), where, file)
    colliders: list[Collider] = []
    group_colliders: list[list[int]] = []
    for g, group in enumerate(objects(secondary.get("colliderGroups"), f"{where}.colliderGroups", file)):
        at = f"{where}.colliderGroups[{g}]"
        node = tree.check(group.get("node"), f"{at}.node", file)
        ids = []
        for k, c in enumerate(objects(group.get("colliders"), f"{at}.colliders", file)):
            radius = number(c.get("radius"), f"{at}.colliders[{k}].radius", file, 0.0)
            if radius <= 0:
                continue
            x, y, z = xyz(c.get("offset"), f"{at}.colliders[{k}].offset", file)
            centre = tree.transform_point(node, (x, y, -z)) @ TURN_VRM0
            ids.append(len(colliders))
            colliders.append(Collider(f"{tree.names[node]}_{k}", centre, radius))
        group_colliders.append(ids)
    groups = []
    for g, group in enumerate(objects(secondary.get("boneGroups"), f"{where}.boneGroups", file)):
        at = f"{where}.boneGroups[{g}]"
        stiffness = group.get("stiffiness", group.get("stiffness"))
        params = {
            "stiffness": number(stiffness, f"{at}.stiffiness", file, DEFAULTS["stiffness"]),
            "dragForce": number(group.get("dragForce"), f"{at}.dragForce", file, DEFAULTS["dragForce"]),
            "gravityPower": number(
                group.get("gravityPower"), f"{at}.gravityPower", file, DEFAULTS["gravityPower"]
            ),
            "hitRadius": number(group.get("hitRadius"), f"{at}.hitRadius", file, DEFAULTS["hitRadius"]),
            "gravityDir": xyz(group.get("gravityDir"), f"{at}.gravityDir", file, DEFAULTS["gravityDir"]),
        }
        bones = items(group.get("bones"), f"{at}.bones", file)
        chains = [
            c
            for b, bone in enumerate(bones)
            for c in _chains(tree, tree.check(bone, f"{at}.bones[{b}]", file))
        ]
        if not chains:
            continue
        ids = []
        for cg in items(group.get("colliderGroups"), f"{at}.colliderGroups", file):
            if isinstance(cg, bool) or not isinstance(cg, int) or not 0 <= cg < len(group_colliders):
                raise CelHairError(
                    f"{at} names collider group {cg!r}, which does not exist", file=file, fix="re-export"
                )
            ids.extend(group_colliders[cg])
        name = text(group.get("comment"), f"{at}.comment", file) or f"{tree.names[chains[0][0]]}_group{g}"
        strands = _strands(tree, chains, [[params] * len(c) for c in chains], TURN_VRM0)
        groups.append(SpringGroup(name, f"VRM 0.x secondaryAnimation.boneGroups[{g}]", strands, ids))
    head = np.zeros(3)
    humanoid = obj(vrm.get("humanoid"), "extensions.VRM.humanoid", file)
    for bone in objects(humanoid.get("humanBones"), "extensions.VRM.humanoid.humanBones", file):
        node = bone.get("node")
        if bone.get("bone") == "head" and isinstance(node, int) and 0 <= node < tree.count:
            head = tree.position(node) @ TURN_VRM0
    return SpringRig("0.x", groups, colliders, head)


def _vrm1_collider(
    c: dict, at: str, tree: NodeTree, file: Path
) -> tuple[int, float, tuple, tuple | None] | None:
    """(node, radius, offset, tail or None) of a sphere or capsule collider; None for other shapes."""
    node = tree.check(c.get("node"), f"{at}.node", file)
    shape = obj(c.get("shape"), f"{at}.shape", file)
    for kind in ("sphere", "capsule"):
        if kind in shape:
            s = obj(shape[kind], f"{at}.shape.{kind}", file, optional=False)
            radius = number(s.get("radius"), f"{at}.shape.{kind}.radius", file, 0.0)
            offset = xyz(s.get("offset"), f"{at}.shape.{kind}.offset", file)
            tail = xyz(s.get("tail"), f"{at}.shape.{kind}.tail", file) if kind == "capsule" else None
            return node, radius, offset, tail
    return None


def _vrm1(document: dict, tree: NodeTree, file: Path) -> SpringRig:
    extensions = obj(document.get("extensions"), "extensions", file)
    where = "extensions.VRMC_springBone"
    spring_ext = obj(extensions.get("VRMC_springBone"), where, file)
    colliders: list[Collider] = []
    index_of: dict[int, int] = {}
    for k, c in enumerate(objects(spring_ext.get("colliders"), f"{where}.colliders", file)):
        read = _vrm1_collider(c, f"{where}.colliders[{k}]", tree, file)
        if read is None or read[1] <= 0:
            continue
        node, radius, offset, tail = read
        centre = tree.transform_point(node, offset)
        tail_world = None if tail is None else tree.transform_point(node, tail)
        index_of[k] = len(colliders)
        colliders.append(Collider(f"{tree.names[node]}_{k}", centre, radius, tail_world))
    groups_json = objects(spring_ext.get("colliderGroups"), f"{where}.colliderGroups", file)
    groups = []
    for s, spring in enumerate(objects(spring_ext.get("springs"), f"{where}.springs", file)):
        at = f"{where}.springs[{s}]"
        joints = objects(spring.get("joints"), f"{at}.joints", file)
        if not joints:
            continue
        nodes = [tree.check(j.get("node"), f"{at}.joints[{i}].node", file) for i, j in enumerate(joints)]
        _check_joint_chain(nodes, tree, at, file)
        params, last = [], dict(DEFAULTS)
        for i, j in enumerate(joints):  # the tail joint usually has no parameters: it keeps its parent's
            last = {
                name: number(j.get(name), f"{at}.joints[{i}].{name}", file, last[name])
                for name in SPRING_PARAMETERS
            } | {
                "gravityDir": xyz(
                    j.get("gravityDir"), f"{at}.joints[{i}].gravityDir", file, last["gravityDir"]
                )
            }
            params.append(last)
        ids = []
        for cg in items(spring.get("colliderGroups"), f"{at}.colliderGroups", file):
            if isinstance(cg, bool) or not isinstance(cg, int) or not 0 <= cg < len(groups_json):
                raise CelHairError(f"{at} names collider group {cg!r}, which does not exist", file=file)
            members = items(groups_json[cg].get("colliders"), f"{where}.colliderGroups[{cg}].colliders", file)
            ids.extend(index_of[c] for c in members if isinstance(c, int) and c in index_of)
        name = text(spring.get("name"), f"{at}.name", file) or f"{tree.names[nodes[0]]}_spring{s}"
        strands = _strands(tree, [nodes], [params], np.eye(3))
        groups.append(SpringGroup(name, f"VRM 1.0 VRMC_springBone.springs[{s}]", strands, ids))
    head = np.zeros(3)
    humanoid = obj(
        obj(extensions.get("VRMC_vrm"), "extensions.VRMC_vrm", file).get("humanoid"), "humanoid", file
    )
    head_bone = obj(obj(humanoid.get("humanBones"), "humanoid.humanBones", file).get("head"), "head", file)
    if isinstance(head_bone.get("node"), int) and 0 <= head_bone["node"] < tree.count:
        head = tree.position(head_bone["node"])
    return SpringRig("1.0", groups, colliders, head)


def _check_joint_chain(nodes: list[int], tree: NodeTree, where: str, file: Path) -> None:
    """A spring's joints are distinct nodes (a repeated node makes a cycle in the chain)."""
    if len(set(nodes)) != len(nodes):
        repeated = next(n for n in nodes if nodes.count(n) > 1)
        raise CelHairError(
            f"{where}.joints names node {repeated} ({tree.names[repeated]}) twice: the chain is a cycle",
            file=file,
            fix="re-export the file; a spring is a chain of distinct joints",
        )


def read_springs(document: dict, file: str | Path) -> SpringRig:
    """The spring rig of a glTF document; a VRM without spring bones raises."""
    file = Path(file)
    extensions = obj(document.get("extensions"), "extensions", file)
    tree = NodeTree(document, file)
    if "VRMC_springBone" in extensions:
        rig = _vrm1(document, tree, file)
    elif "VRM" in extensions:
        rig = _vrm0(document, tree, file)
    else:
        raise CelHairError(
            "glTF without spring bones (neither VRMC_springBone nor VRM secondaryAnimation)",
            file=file,
            fix="pass a VRM whose hair has spring bones",
        )
    if not rig.groups:
        raise CelHairError(
            f"VRM {rig.version} without spring bones: no spring group has a bone",
            file=file,
            fix="pass a VRM whose hair has spring-bone chains",
        )
    return rig
