"""Skeleton arrays round-trip through USD files, at time codes and in world space."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom

from celhair.errors import CelHairError
from celhair.schemas.skeleton import (
    Skeletons,
    column_bounds,
    points_extent,
    read_skeletons,
    write_point_samples,
    write_skeletons,
)
from celhair.usd_specs import define_prim_spec


def _random_skeletons(rng: np.random.Generator, path: str, curves: int) -> Skeletons:
    counts = rng.integers(2, 15, size=curves)
    n = int(counts.sum())
    return Skeletons(
        path=path,
        points=rng.normal(size=(n, 3)),
        counts=counts,
        radius=rng.uniform(0.001, 0.05, n),
        weight=rng.uniform(0.2, 2.0, n),
        threshold=float(rng.uniform(0.1, 0.9)),
        spline=str(rng.choice(["naturalCubic", "catmullRom", "linear"])),
    )


def _groom_layer() -> Sdf.Layer:
    layer = Sdf.Layer.CreateAnonymous("groom.usda")
    layer.defaultPrim = "Groom"
    define_prim_spec(layer, "/Groom", "Xform")
    return layer


@pytest.mark.parametrize("seed", range(4))
def test_arrays_round_trip_through_a_file(tmp_path, seed):
    rng = np.random.default_rng(seed)
    originals = [_random_skeletons(rng, f"/Groom/Wisp{i}", int(rng.integers(1, 30))) for i in range(3)]
    layer = _groom_layer()
    write_skeletons(layer, originals)
    path = tmp_path / f"groom{seed}.{'usdc' if seed % 2 else 'usda'}"
    layer.Export(str(path))
    read = read_skeletons(Usd.Stage.Open(str(path)))
    assert [s.path for s in read] == [s.path for s in originals]
    for got, want in zip(read, originals, strict=True):
        np.testing.assert_array_equal(got.counts, want.counts)
        np.testing.assert_allclose(got.points, want.points.astype(np.float32), rtol=0, atol=0)
        np.testing.assert_allclose(got.radius, want.radius.astype(np.float32), rtol=0, atol=0)
        np.testing.assert_allclose(got.weight, want.weight.astype(np.float32), rtol=0, atol=0)
        assert got.threshold == pytest.approx(want.threshold, rel=1e-7)
        assert got.spline == want.spline
        stage = Usd.Stage.Open(str(path))
        prim = stage.GetPrimAtPath(want.path)
        np.testing.assert_allclose(np.array(prim.GetAttribute("widths").Get()), 2 * got.radius, rtol=1e-6)
        extent = np.array(prim.GetAttribute("extent").Get())
        assert (extent[0] <= got.points.min(axis=0)).all() and (extent[1] >= got.points.max(axis=0)).all()


def test_time_samples_and_world_transform(tmp_path):
    layer = _groom_layer()
    spec = layer.GetPrimAtPath("/Groom")
    op = Sdf.AttributeSpec(spec, "xformOp:translate", Sdf.ValueTypeNames.Double3)
    op.default = Gf.Vec3d(1.0, 2.0, 3.0)
    order = Sdf.AttributeSpec(spec, "xformOpOrder", Sdf.ValueTypeNames.TokenArray, Sdf.VariabilityUniform)
    order.default = ["xformOp:translate"]
    rest = Skeletons("/Groom/Wisp", [[0, 0, 0], [0, 0, -1], [0, 0, -2]], [3], [0.1] * 3, [1] * 3)
    write_skeletons(layer, [rest])
    frames = np.stack([rest.points + [0.1 * t, 0, 0] for t in range(3)])
    write_point_samples(layer, "/Groom/Wisp", [1.0, 2.0, 3.0], frames, rest.radius)
    layer.Export(str(tmp_path / "g.usdc"))
    stage = Usd.Stage.Open(str(tmp_path / "g.usdc"))
    for t in range(3):
        (sk,) = read_skeletons(stage, 1.0 + t)
        np.testing.assert_allclose(sk.points, frames[t], atol=1e-6)
        np.testing.assert_allclose(sk.world_points(), frames[t] + [1, 2, 3], atol=1e-6)
        extent = np.array(
            UsdGeom.BasisCurves(stage.GetPrimAtPath("/Groom/Wisp")).GetExtentAttr().Get(1.0 + t)
        )
        np.testing.assert_allclose(extent[0], frames[t].min(axis=0) - 0.1, atol=1e-6)


def test_bad_arrays_are_refused_before_anything_is_written():
    layer = _groom_layer()
    bad = Skeletons("/Groom/Bad", [[0, 0, 0], [0, 0, 1]], [2], [0.1, -0.1], [1, 1])
    with pytest.raises(CelHairError, match="is not positive"):
        write_skeletons(layer, [bad])
    assert not layer.GetPrimAtPath("/Groom/Bad")


def test_the_bad_prim_among_many_is_named():
    layer = _groom_layer()
    rng = np.random.default_rng(3)
    many = [_random_skeletons(rng, f"/Groom/W{i}", 2) for i in range(50)]
    many[31].weight[0] = np.nan
    with pytest.raises(CelHairError, match="/Groom/W31.*weight\\[0\\] is not finite"):
        write_skeletons(layer, many)
    assert not layer.GetPrimAtPath("/Groom/W0")


def test_bulk_extents_match_per_prim_extents():
    rng = np.random.default_rng(4)
    many = [_random_skeletons(rng, f"/Groom/W{i}", int(rng.integers(1, 5))) for i in range(20)]
    layer = _groom_layer()
    write_skeletons(layer, many)
    for sk in many:
        got = np.array(layer.GetAttributeAtPath(f"{sk.path}.extent").default)
        np.testing.assert_allclose(got, sk.extent(), rtol=1e-6)


def test_column_bounds_and_extent_equal_numpy_axis_reductions():
    """column_bounds is min/max(axis=0) exactly (NaN and signed zeros included), and
    points_extent the bounds grown by each radius."""
    rng = np.random.default_rng(3)
    points = rng.normal(0.0, 10.0, (1000, 3))
    points[17, 1], points[400, 0] = np.nan, -0.0
    for values in (points, points[:1], points.astype(np.float32), points[:, :2]):
        lo, hi = column_bounds(values)
        for got, want in ((lo, values.min(axis=0)), (hi, values.max(axis=0))):
            assert got.dtype == want.dtype
            np.testing.assert_array_equal(got, want)
            assert np.array_equal(np.signbit(got), np.signbit(want))
    finite, radius = points[np.isfinite(points).all(axis=1)], rng.uniform(0.0, 1.0, 999)
    np.testing.assert_array_equal(
        points_extent(finite, radius), [(finite - radius[:, None]).min(0), (finite + radius[:, None]).max(0)]
    )
