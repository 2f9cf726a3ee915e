"""The .hair and .data readers on fixtures written from the specification, and
their one-line errors through the command line."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import UsdGeom

from celhair.fileio import open_stage
from celhair.importers.cem_hair import read_hair
from celhair.importers.detect import detect_format
from celhair.importers.hairsalon_data import read_data
from celhair.schemas.skeleton import read_skeletons
from tests.conftest import assert_stage_valid, run_cli
from tests.importers.hair_files import write_data, write_hair


def _strands(seed: int, counts: list[int]) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    counts = np.array(counts)
    steps = rng.normal(scale=0.5, size=(int(counts.sum()), 3))
    points = np.cumsum(steps, axis=0).astype(np.float32).astype(np.float64)
    return points, counts


def test_hair_with_segments_thickness_transparency_colours(tmp_path):
    points, counts = _strands(1, [4, 7, 2, 5])
    thickness = np.linspace(0.1, 0.5, points.shape[0])
    transparency = np.linspace(0.0, 0.5, points.shape[0])
    colors = np.random.default_rng(2).uniform(size=(points.shape[0], 3))
    path = write_hair(
        tmp_path / "a.hair", points, counts, thickness=thickness, transparency=transparency, colors=colors
    )
    strands = read_hair(path)
    np.testing.assert_array_equal(strands.counts, counts)
    np.testing.assert_array_equal(strands.points, points)
    np.testing.assert_allclose(strands.attributes["radius"], thickness / 2, rtol=1e-6)
    np.testing.assert_allclose(strands.attributes["opacity"], 1 - transparency, rtol=1e-6)
    np.testing.assert_allclose(strands.attributes["color"], colors, rtol=1e-6)


def test_hair_without_segments_uses_default_count(tmp_path):
    points, counts = _strands(3, [6, 6, 6])
    path = write_hair(tmp_path / "b.hair", points, counts, segments_array=False, default_segments=5)
    strands = read_hair(path)
    np.testing.assert_array_equal(strands.counts, [6, 6, 6])
    np.testing.assert_array_equal(strands.points, points)
    assert "radius" not in strands.attributes and "color" not in strands.attributes


def test_hair_import_keeps_points_radius_and_colours(tmp_path):
    points, counts = _strands(4, [5, 8, 3])
    thickness = np.full(points.shape[0], 0.4)
    colors = np.random.default_rng(5).uniform(size=(points.shape[0], 3))
    src = write_hair(tmp_path / "c.hair", points, counts, thickness=thickness, colors=colors)
    out = tmp_path / "groom.usda"
    result = run_cli("import", src, "-o", out)
    assert result.code == 0, result.err
    assert_stage_valid(out)
    stage = open_stage(out)
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.01)
    assert UsdGeom.GetStageUpAxis(stage) == "Z"
    (sk,) = read_skeletons(stage)
    np.testing.assert_allclose(sk.points, points, rtol=1e-6)
    np.testing.assert_array_equal(sk.counts, counts)
    np.testing.assert_allclose(sk.radius, 0.2, rtol=1e-6)
    colour = np.asarray(UsdGeom.PrimvarsAPI(stage.GetPrimAtPath(sk.path)).GetPrimvar("displayColor").Get())
    np.testing.assert_allclose(colour, colors, rtol=1e-6)


def test_data_import_same_points_y_up_turned_to_z_up(tmp_path):
    points, counts = _strands(6, [3, 9, 1, 4])  # the 1-point strand is a bare scalp sample
    src = write_data(tmp_path / "d.data", points, counts)
    strands = read_data(src)
    np.testing.assert_array_equal(strands.points, points)
    np.testing.assert_array_equal(strands.counts, counts)
    out = tmp_path / "groom.usda"
    result = run_cli("import", src, "-o", out)
    assert result.code == 0, result.err
    assert "1 hairless strand(s) dropped" in result.out
    assert_stage_valid(out)
    stage = open_stage(out)
    (sk,) = read_skeletons(stage)
    keep = np.repeat(counts >= 2, counts)
    np.testing.assert_allclose(sk.points, points[keep], rtol=1e-6)  # points stay in source axes
    y_up_to_z_up = sk.world_points()
    np.testing.assert_allclose(y_up_to_z_up, points[keep][:, [0, 2, 1]] * [1, -1, 1], rtol=1e-6, atol=1e-9)
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0


def test_format_by_content_not_extension(tmp_path):
    points, counts = _strands(7, [3, 3])
    hair = write_hair(tmp_path / "strands.bin", points, counts)
    data = write_data(tmp_path / "strands.dat", points, counts)
    assert detect_format(hair) == "hair"
    assert detect_format(data) == "data"
    out = tmp_path / "groom.usda"
    assert run_cli("import", hair, "-o", out).code == 0


def _bad_inputs(tmp_path):
    points, counts = _strands(8, [4, 4, 4])
    yield (
        "header counts exceed the file",
        write_hair(tmp_path / "big.hair", points, counts, header_points=10_000),
    )
    yield "wrong magic", write_hair(tmp_path / "magic.hair", points, counts, magic=b"HAIX")
    full = write_hair(tmp_path / "full.hair", points, counts, thickness=np.ones(len(points)))
    truncated = tmp_path / "truncated.hair"
    truncated.write_bytes(full.read_bytes()[:-10])
    yield "truncated thickness array", truncated
    short = tmp_path / "short.hair"
    short.write_bytes(full.read_bytes()[:60])
    yield "truncated header", short
    data = write_data(tmp_path / "full.data", points, counts)
    cut = tmp_path / "cut.data"
    cut.write_bytes(data.read_bytes()[:-8])
    yield "truncated .data", cut
    lying = tmp_path / "lying.data"
    lying.write_bytes((10**6).to_bytes(4, "little") + data.read_bytes()[4:])
    yield ".data header counts exceed the file", lying


@pytest.mark.parametrize("case", range(6))
def test_bad_strand_files_one_line_exit_2_nothing_written(tmp_path, case):
    what, path = list(_bad_inputs(tmp_path))[case]
    before = path.read_bytes()
    out = tmp_path / "groom.usda"
    result = run_cli("import", path, "-o", out)
    assert result.code == 2, what
    lines = result.err.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and "Traceback" not in result.err, (what, result.err)
    assert not out.exists(), what
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".groom")) == [], what
    assert path.read_bytes() == before
