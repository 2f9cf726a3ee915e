"""BasisCurves from OpenUSD's own example stage become skeletons with the same
points and radius = widths / 2."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from celhair.fileio import open_stage
from celhair.importers.usd_curves import ZERO_WIDTH_FLOOR
from celhair.schemas.skeleton import read_skeletons
from tests.conftest import assert_stage_valid, run_cli

# Expected per-vertex radius of each curve in basisCurves.usda, worked out by
# hand from its widths: constant 0.5 -> 0.25 everywhere; linear varying = one
# width per vertex; Bezier varying (7 vertices, 2 segments) = widths at
# vertices 0, 3, 6, linear in between; vertex widths as they are.
LINEAR_VARYING = np.array([0, 0.5, 0.5, 0.8, 0.5, 0.5, 0]) / 2
EXPECTED = {
    "Linear/Tubes/ConstantWidth": np.full(7, 0.25),
    "Linear/Tubes/VaryingWidth": LINEAR_VARYING,
    "Linear/Ribbons/VaryingWidth": LINEAR_VARYING,
    "Linear/Ribbons/ConstantWidth": np.full(7, 0.25),
    "Cubic/Tubes/ConstantWidth": np.full(7, 0.25),
    "Cubic/Tubes/VaryingWidth": np.array([0, 0.8 / 3, 1.6 / 3, 0.8, 1.6 / 3, 0.8 / 3, 0]) / 2,
    "Cubic/Tubes/VertexWidth": LINEAR_VARYING,
    "Cubic/Ribbons/ConstantWidth": np.full(7, 0.25),
    "Cubic/Ribbons/VaryingWidth": np.array([0.5, 0.6, 0.7, 0.8, 0.7, 0.6, 0.5]) / 2,
    "Cubic/Ribbons/VertexWidth": LINEAR_VARYING,
}


@pytest.fixture(scope="module")
def imported(shared_data, tmp_path_factory):
    out = tmp_path_factory.mktemp("curves") / "groom.usda"
    result = run_cli("import", shared_data / "usd" / "basisCurves.usda", "-o", out)
    assert result.code == 0, result.err
    return out


def test_every_curve_keeps_points_and_gets_half_widths(imported, shared_data):
    assert_stage_valid(imported)
    source = open_stage(shared_data / "usd" / "basisCurves.usda")
    stage = open_stage(imported)
    skeletons = {sk.path.removeprefix("/Character/Head/Hair/"): sk for sk in read_skeletons(stage)}
    assert set(skeletons) == set(EXPECTED)
    cache = UsdGeom.XformCache(Usd.TimeCode.Default())
    for name, radius in EXPECTED.items():
        sk = skeletons[name]
        src = UsdGeom.BasisCurves(source.GetPrimAtPath("/" + name))
        np.testing.assert_array_equal(sk.points, np.asarray(src.GetPointsAttr().Get(), dtype=np.float64))
        np.testing.assert_array_equal(sk.counts, np.asarray(src.GetCurveVertexCountsAttr().Get()))
        floor = ZERO_WIDTH_FLOOR * radius.max()
        np.testing.assert_allclose(sk.radius, np.where(radius > 0, radius, floor), rtol=1e-6, err_msg=name)
        # Same place in the world once the source's Y up is turned to Z up: (x, y, z) -> (x, -z, y).
        src_world = np.array(cache.GetLocalToWorldTransform(src.GetPrim()))
        src_points = np.c_[sk.points, np.ones(len(sk.points))] @ src_world
        np.testing.assert_allclose(sk.world_points(), src_points[:, [0, 2, 1]] * [1, -1, 1], atol=1e-9)
        assert sk.spline == ("linear" if name.startswith("Linear") else "naturalCubic")
    assert UsdGeom.GetStageMetersPerUnit(stage) == UsdGeom.GetStageMetersPerUnit(source)


def test_scale_and_up_overrides(shared_data, tmp_path):
    out = tmp_path / "groom.usda"
    result = run_cli(
        "import", shared_data / "usd" / "basisCurves.usda", "-o", out, "--scale", "0.5", "--up", "y"
    )
    assert result.code == 0, result.err
    stage = open_stage(out)
    assert UsdGeom.GetStageMetersPerUnit(stage) == 0.5
    assert UsdGeom.GetStageUpAxis(stage) == "Y"
    assert_stage_valid(out)
    # With the source's own up axis there is no axes change on Hair.
    assert not stage.GetPrimAtPath("/Character/Head/Hair").GetAttribute("xformOp:transform")


def test_unit_test_stage_imports_and_validates(shared_data, tmp_path):
    out = tmp_path / "groom.usda"
    result = run_cli("import", shared_data / "usd" / "testUsdGeomBasisCurves.usda", "-o", out)
    assert result.code == 0, result.err
    assert_stage_valid(out)
    assert read_skeletons(open_stage(out))
