"""``celhair cook``: mesh and curve round trips on the examples (the cooked stages
validate, reopen, are sampled at every frame and record their sources), the mesh
against the analytic tube, and bad input (one line, exit 2, nothing written)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom

from celhair._core.procedurals import iso_fraction
from celhair.fileio import open_stage
from celhair.procedurals.cook import cook_curves_frame, cook_mesh_frame, cooked_prims, skeleton_curves
from celhair.procedurals.field import Field
from celhair.schemas.skeleton import Skeletons
from tests.conftest import assert_stage_valid, assert_time_sampled, run_cli
from tests.procedurals import oracle

SIDE_TAIL = "/Character/Head/Hair/SideTail"
WISP = "/Character/Head/Hair/Wisp"


def test_cook_mesh_round_trip(examples_dir, tmp_path):
    out = tmp_path / "mesh.usdc"
    res = run_cli(
        "cook",
        examples_dir / "side-tail" / "shot.usda",
        "--to",
        "mesh",
        "--frames",
        "1-2",
        "--voxel",
        "0.003",
        "-o",
        out,
        "--quiet",
    )
    assert res.code == 0, res.err
    assert_stage_valid(out)
    stage = open_stage(out)
    (proc,) = cooked_prims(stage)
    assert proc.GetPath() == Sdf.Path(SIDE_TAIL + "Cooked")
    assert proc.GetRelationship("celhair:sources").GetTargets() == [Sdf.Path(SIDE_TAIL)]
    mesh_path = f"{proc.GetPath()}/Mesh"
    for attr in ("points", "normals", "faceVertexIndices", "faceVertexCounts", "extent"):
        assert_time_sampled(out, f"{mesh_path}.{attr}", 1, 2)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(mesh_path))
    points = np.asarray(mesh.GetPointsAttr().Get(1))
    normals = np.asarray(mesh.GetNormalsAttr().Get(1))
    indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(1)).reshape(-1, 3)
    assert len(points) > 1000 and indices.max() < len(points)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-5)
    # Vertices lie on the surface (f = 0 to within the lattice's interpolation error)
    # and the mesh is wound with its normals.
    src = open_stage(examples_dir / "side-tail" / "shot.usda")
    field = Field.from_stage(src, 1)
    to_world = np.array(
        UsdGeom.Xformable(src.GetPrimAtPath("/Character/Head/Hair")).ComputeLocalToWorldTransform(1)
    )
    world = points @ to_world[:3, :3] + to_world[3, :3]
    value, grad = field.value_grad(world)
    assert np.median(np.abs(value) / np.linalg.norm(grad, axis=1)) < 0.1 * 0.003
    tri = points[indices]
    winding = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    agree = np.einsum("ij,ij->i", winding, normals[indices].sum(axis=1)) > 0
    assert agree.mean() > 0.99
    # Reopens with the source composed underneath.
    assert stage.GetPrimAtPath(SIDE_TAIL).IsValid()


def test_cook_curves_round_trip(examples_dir, tmp_path):
    out = tmp_path / "curves.usda"
    res = run_cli("cook", examples_dir / "split-merge" / "shot.usda", "--to", "curves", "-o", out, "--quiet")
    assert res.code == 0, res.err
    assert_stage_valid(out)
    stage = open_stage(out)
    (proc,) = cooked_prims(stage)
    assert proc.GetAttribute("proceduralSystem").Get() == "celhair"
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath(f"{proc.GetPath()}/Curves"))
    start, end = int(stage.GetStartTimeCode()), int(stage.GetEndTimeCode())
    assert (start, end) == (1, 49)
    assert_time_sampled(out, f"{curves.GetPath()}.points", start, end)
    counts = np.asarray(curves.GetCurveVertexCountsAttr().Get(1))
    assert counts.tolist() == [11 * 4 + 1] * 7
    assert curves.GetTypeAttr().Get() == "cubic" and curves.GetBasisAttr().Get() == "catmullRom"
    widths = np.asarray(curves.GetWidthsAttr().Get(1))
    assert np.all(widths > 0)


def test_curves_follow_the_natural_spline_and_iso_width():
    pts = np.array([[0, 0, 0], [0.03, 0, 0.01], [0.05, 0.02, 0.05], [0.06, 0.05, 0.08]])
    sk = Skeletons(
        path="/S",
        points=pts,
        counts=[4],
        radius=[0.02, 0.018, 0.015, 0.01],
        weight=[1, 1.2, 1, 0.9],
        threshold=0.35,
    )
    field = Field([sk])
    frame = cook_curves_frame(field, samples=4)
    assert frame.counts.tolist() == [13]
    np.testing.assert_allclose(frame.points[::4], pts, atol=1e-6)  # passes through every node
    x = iso_fraction(np.array(sk.weight), 0.35)
    np.testing.assert_allclose(frame.widths[::4], 2 * np.array(sk.radius) * x, rtol=1e-5)
    # f = 0 at half the width off an isolated skeleton's node, perpendicular to it.
    tangent = field.core.span_coefficients[0, :3, 2]
    side = np.cross(tangent, [0, 0, 1.0])
    side /= np.linalg.norm(side)
    assert abs(field.value((pts[0] + side * frame.widths[0] / 2)[None])[0]) < 1e-5


def test_skeleton_curves_equal_the_fields_curves_without_building_one(examples_dir):
    from celhair.schemas.skeleton import read_skeletons

    stage = open_stage(examples_dir / "split-merge" / "shot.usda")
    skeletons = read_skeletons(stage, Usd.TimeCode(1.0))
    assert skeletons
    for sk in skeletons:
        want = cook_curves_frame(Field([sk]), samples=6)
        got = skeleton_curves(sk, samples=6)
        for name in ("points", "counts", "widths"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=sk.path)
    bad = dataclasses.replace(skeletons[0], points=np.full_like(skeletons[0].points, np.nan))
    with pytest.raises(ValueError):
        skeleton_curves(bad)


def test_mesh_of_a_straight_tube_has_the_analytic_radius():
    z = np.arange(8) * 0.03
    sk = Skeletons(
        path="/S",
        points=np.stack([np.zeros(8), np.zeros(8), z], 1),
        counts=[8],
        radius=np.full(8, 0.02),
        weight=np.ones(8),
        threshold=0.35,
    )
    frame = cook_mesh_frame(Field([sk]), 0.001)
    middle = (frame.points[:, 2] > 0.03) & (frame.points[:, 2] < 0.18)
    radius = np.linalg.norm(frame.points[middle, :2], axis=1)
    expected = 0.02 * iso_fraction(np.array([1.0]), 0.35)[0]
    assert np.abs(radius - expected).max() < 0.25 * 0.001  # a fraction of a voxel
    radial = frame.points[middle] * [1, 1, 0] / radius[:, None]
    np.testing.assert_allclose(frame.normals[middle], radial, atol=1e-4)


def test_split_merge_example_splits_when_spread(examples_dir):
    """Cross-sections near the tip: one wisp when gathered; the three fanned-out
    skeletons leave it as strands of their own when spread (figs. 12-13)."""
    import dataclasses

    from scipy import ndimage

    from celhair.schemas.skeleton import read_skeletons

    stage = open_stage(examples_dir / "split-merge" / "groom.usda")
    hair = stage.GetPrimAtPath("/Character/Head/Hair")
    for variant, expected in (("gathered", 1), ("spread", 4)):
        hair.GetVariantSets().GetVariantSet("tips").SetVariantSelection(variant)
        (sk,) = read_skeletons(stage)
        sk = dataclasses.replace(sk, local_to_world=np.eye(4))  # skeleton space: z runs down the wisp
        for mode in ("default", "paper"):
            field = Field([sk], mode=mode)
            for node in (8, 10):
                c = sk.points[node]
                x, y = np.meshgrid(*(np.linspace(v - 0.12, v + 0.12, 481) for v in c[:2]), indexing="ij")
                plane = np.stack([x, y, np.full_like(x, c[2])], -1).reshape(-1, 3)
                inside = (field.value(plane) > 0).reshape(x.shape)
                assert ndimage.label(inside)[1] == expected, (variant, mode, node)


@pytest.mark.parametrize(
    "break_it, message",
    [
        (lambda pts, r, c: pts.__setitem__((3, 1), np.nan), "not finite"),
        (lambda pts, r, c: r.__setitem__(2, np.inf), "not finite"),
        (lambda pts, r, c: pts.__setitem__(slice(0, 12), pts[0]), "zero length"),
        (lambda pts, r, c: c.__setitem__(slice(0, 2), [1, 23]), "too few vertices"),
    ],
)
def test_bad_input_names_the_prim_exits_2_and_writes_nothing(example_copy, tmp_path, break_it, message):
    folder = example_copy("split-merge")
    groom = folder / "groom.usda"
    layer = Sdf.Layer.FindOrOpen(str(groom))
    stage = Usd.Stage.Open(layer)
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath(WISP))
    pts = np.array(curves.GetPointsAttr().Get(), dtype=np.float64)
    radius_attr = stage.GetPrimAtPath(WISP).GetAttribute("primvars:celhair:radius")
    r = np.array(radius_attr.Get(), dtype=np.float64)
    counts = np.array(curves.GetCurveVertexCountsAttr().Get())
    break_it(pts, r, counts)
    curves.GetPointsAttr().Set(pts.astype(np.float32))
    radius_attr.Set(r.astype(np.float32))
    curves.GetCurveVertexCountsAttr().Set(counts.astype(np.int32))
    layer.Save()
    before = sorted(p.name for p in folder.iterdir())
    for to in ("mesh", "curves"):
        out = folder / f"out-{to}.usdc"
        res = run_cli("cook", groom, "--to", to, "--voxel", "0.004", "-o", out, "--quiet")
        assert res.code == 2, res.err
        lines = res.err.strip().splitlines()
        assert len(lines) == 1 and WISP in lines[0] and message in lines[0], res.err
        assert not out.exists()
    assert sorted(p.name for p in folder.iterdir()) == before


def test_cook_help_lists_every_flag():
    res = run_cli("cook", "--help")
    assert res.code == 0
    for flag in ("--to", "--frames", "--voxel", "--mode", "--samples", "--threads", "-o", "example:"):
        assert flag in res.out
    assert run_cli("cook", "missing.usda", "--to", "mesh", "-o", "x.usdc").code == 2


def test_one_cooked_mesh_per_skeleton_prim_in_paper_mode(tmp_path):
    from celhair.schemas.skeleton import write_skeletons
    from celhair.usd_specs import define_prim_spec

    layer = Sdf.Layer.CreateNew(str(tmp_path / "two.usda"))
    layer.pseudoRoot.SetInfo("upAxis", "Z")
    layer.pseudoRoot.SetInfo("metersPerUnit", 1.0)
    layer.defaultPrim = "Hair"
    define_prim_spec(layer, "/Hair", "Xform")
    z = np.arange(5) * 0.03
    line = np.stack([np.zeros(5), np.zeros(5), z], 1)
    prims = [
        Skeletons(
            path=f"/Hair/{name}",
            points=line + [x, 0, 0],
            counts=[5],
            radius=np.full(5, 0.02),
            weight=np.ones(5),
            threshold=0.35,
        )
        for name, x in (("A", 0.0), ("B", 0.2))
    ]
    write_skeletons(layer, prims)
    layer.Save()
    out = tmp_path / "two.mesh.usda"
    res = run_cli(
        "cook",
        tmp_path / "two.usda",
        "--to",
        "mesh",
        "--mode",
        "paper",
        "--voxel",
        "0.002",
        "-o",
        out,
        "--quiet",
    )
    assert res.code == 0, res.err
    assert_stage_valid(out)
    stage = open_stage(out)
    cooked = cooked_prims(stage)
    assert [str(p.GetPath()) for p in cooked] == ["/Hair/ACooked", "/Hair/BCooked"]
    for proc, sk in zip(cooked, prims, strict=True):
        assert proc.GetRelationship("celhair:sources").GetTargets() == [Sdf.Path(sk.path)]
        assert proc.GetAttribute("primvars:celhair:cook:mode").Get() == "paper"
        points = np.asarray(UsdGeom.Mesh(stage.GetPrimAtPath(f"{proc.GetPath()}/Mesh")).GetPointsAttr().Get())
        centre = sk.points[:, 0].mean()
        assert np.abs(points[:, 0] - centre).max() < 0.02  # each mesh wraps its own skeleton only


def test_cooked_mesh_carries_head_frame_latitude_longitude_uvs_and_colour(examples_dir, tmp_path):
    """Per vertex: latitude = N . E_z and longitude = atan2(N . E_y, N . E_x) in the head
    frame (here the hair is tilted 90 degrees inside a rolled head, so parent space
    is not the head frame), the latlong UV set built from them, and displayColor."""
    shot = tmp_path / "tilted.usda"
    layer = Sdf.Layer.CreateNew(str(shot))
    layer.subLayerPaths.append(str(examples_dir / "side-tail" / "shot.usda"))
    layer.defaultPrim = "Character"
    layer.pseudoRoot.SetInfo("upAxis", "Z")
    layer.pseudoRoot.SetInfo("metersPerUnit", 1.0)
    hair = Sdf.CreatePrimInLayer(layer, "/Character/Head/Hair")
    Sdf.AttributeSpec(hair, "xformOp:rotateX", Sdf.ValueTypeNames.Float).default = 90.0
    order = Sdf.AttributeSpec(hair, "xformOpOrder", Sdf.ValueTypeNames.TokenArray, Sdf.VariabilityUniform)
    order.default = ["xformOp:rotateX"]
    layer.Save()
    out = tmp_path / "mesh.usdc"
    frame = 7  # the sway's largest roll
    res = run_cli(
        "cook", shot, "--to", "mesh", "--frames", f"{frame}-{frame}", "--voxel", "0.003", "-o", out, "--quiet"
    )
    assert res.code == 0, res.err
    assert_stage_valid(out)
    stage = open_stage(out)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(SIDE_TAIL + "Cooked/Mesh"))
    primvars = UsdGeom.PrimvarsAPI(mesh)
    normals = np.asarray(mesh.GetNormalsAttr().Get(frame), dtype=np.float64)
    latitude = np.asarray(primvars.GetPrimvar("celhair:latitude").Get(frame))
    longitude = np.asarray(primvars.GetPrimvar("celhair:longitude").Get(frame))
    uv = primvars.GetPrimvar("latlong")
    assert uv.GetTypeName() == Sdf.ValueTypeNames.TexCoord2fArray and uv.GetInterpolation() == "vertex"
    uv = np.asarray(uv.Get(frame))
    assert len(latitude) == len(longitude) == len(uv) == len(normals)
    # The expected values straight from the composed transforms.
    parent = np.array(
        UsdGeom.Xformable(stage.GetPrimAtPath("/Character/Head/Hair")).ComputeLocalToWorldTransform(frame)
    )
    head = np.array(
        UsdGeom.Xformable(stage.GetPrimAtPath("/Character/Head")).ComputeLocalToWorldTransform(frame)
    )
    axes = head[:3, :3] / np.linalg.norm(head[:3, :3], axis=1, keepdims=True)
    assert abs(axes[2] @ [0.0, 0.0, 1.0]) < 0.999  # the head is rolled at this frame
    world = normals @ parent[:3, :3]
    world /= np.linalg.norm(world, axis=1, keepdims=True)
    np.testing.assert_allclose(latitude, world @ axes[2], atol=1e-5)
    # Longitude compared as a direction (the angle wraps at +-pi).
    expected = np.arctan2(world @ axes[1], world @ axes[0])
    np.testing.assert_allclose(np.cos(longitude), np.cos(expected), atol=1e-4)
    np.testing.assert_allclose(np.sin(longitude), np.sin(expected), atol=1e-4)
    np.testing.assert_allclose(uv[:, 1], 0.5 * (latitude + 1.0), atol=1e-6)
    np.testing.assert_allclose(uv[:, 0], longitude / (2 * np.pi) + 0.5, atol=1e-6)
    assert latitude.min() < -0.9 and latitude.max() > 0.9  # a closed surface sees every latitude
    colour = primvars.GetPrimvar("displayColor")
    assert colour.GetInterpolation() == "constant"
    skeleton_colour = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath(SIDE_TAIL)).GetPrimvar("displayColor").Get()
    np.testing.assert_allclose(np.asarray(colour.Get()), np.asarray(skeleton_colour))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_iso_fraction_solves_the_density_kernel(dtype):
    weight = np.array([0.2, 0.35, 0.4, 0.5, 0.9, 1.0, 3.0, 50.0], dtype)
    x = iso_fraction(weight, 0.35)
    assert x.dtype == dtype
    surface = weight > 0.35
    assert np.all(x[~surface] == 0.0)
    tol = 1e-6 if dtype == np.float32 else 1e-12
    np.testing.assert_allclose(
        oracle.density(x[surface].astype(np.float64)) * weight[surface], 0.35, rtol=tol
    )
