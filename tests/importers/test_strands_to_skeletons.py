"""Resampling, wisp clustering and the closed-surface radius default."""

from __future__ import annotations

import numpy as np
import pytest

from celhair.fileio import open_stage
from celhair.importers.resample import resample_count, resample_tolerance
from celhair.importers.spacing import closing_radius, kernel, radius_per_spacing
from celhair.importers.strands import Strands
from celhair.importers.wisps import gather_wisps
from celhair.schemas.skeleton import read_skeletons
from tests.conftest import assert_stage_valid, run_cli
from tests.importers.hair_files import synthetic_strands, write_hair


def curly(strands: int = 40, points: int = 300, seed: int = 0) -> Strands:
    """Seeded helices of varying radius, pitch and length, with uneven point spacing."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(strands):
        u = np.sort(rng.uniform(0, 1, points))
        u[0], u[-1] = 0.0, 1.0
        turns, radius, length = rng.uniform(1, 3), rng.uniform(0.5, 1.5), rng.uniform(10, 30)
        a = 2 * np.pi * turns * u
        out.append(np.c_[radius * np.cos(a), radius * np.sin(a), -length * u] + rng.normal(size=3) * 5)
    return Strands(np.concatenate(out), np.full(strands, points))


def _point_to_polyline(p: np.ndarray, line: np.ndarray) -> np.ndarray:
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.clip(np.einsum("pij,ij->pi", p[:, None, :] - a[None], ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
    closest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(p[:, None, :] - closest, axis=2).min(axis=1)


@pytest.mark.parametrize("nodes", [40, 64])
def test_resample_count_keeps_length_within_one_percent(nodes):
    """Up to 3 turns of curl: 40 nodes are over 13 per turn, where chords lose < 1 %."""
    strands = curly()
    out = resample_count(strands, nodes)
    assert (out.counts == nodes).all()
    np.testing.assert_allclose(out.roots(), strands.roots())
    np.testing.assert_allclose(out.tips(), strands.tips())
    ratio = out.lengths() / strands.lengths()
    assert (ratio <= 1 + 1e-9).all() and (ratio >= 0.99).all(), ratio.min()


def test_resample_count_spaces_nodes_evenly_by_arc_length():
    # A straight strand with uneven points: the nodes land at equal distances.
    u = np.array([0.0, 0.05, 0.1, 0.7, 0.71, 1.0])
    strands = Strands(np.c_[u * 3, u * 4, 0 * u], [6], {"radius": u})
    out = resample_count(strands, 11)
    np.testing.assert_allclose(np.linalg.norm(np.diff(out.points, axis=0), axis=1), 0.5)
    np.testing.assert_allclose(
        out.attributes["radius"], np.linspace(0, 1, 11)
    )  # interpolated with the points


@pytest.mark.parametrize("tolerance", [0.05, 0.2])
def test_resample_tolerance_stays_within_tolerance(tolerance):
    strands = curly(strands=12)
    out = resample_tolerance(strands, tolerance)
    assert out.point_count < strands.point_count
    for i in range(strands.strand_count):
        src = strands.points[strands.offsets[i] : strands.offsets[i + 1]]
        kept = out.points[out.offsets[i] : out.offsets[i + 1]]
        assert _point_to_polyline(src, kept).max() <= tolerance * (1 + 1e-9)
        np.testing.assert_array_equal(kept[[0, -1]], src[[0, -1]])


def test_tolerance_within_one_percent_length_when_fine():
    strands = curly(strands=12)
    ratio = resample_tolerance(strands, 0.02).lengths() / strands.lengths()
    assert (ratio >= 0.99).all()


def test_clustering_10000_strands_into_50_wisps_is_deterministic():
    points, counts = synthetic_strands(10_000, 16, seed=3)
    strands = Strands(points, counts)
    first = gather_wisps(strands, 50, per_wisp=7, seed=11)
    again = gather_wisps(strands, 50, per_wisp=7, seed=11)
    other = gather_wisps(strands, 50, per_wisp=7, seed=12)
    assert len(first) == 50
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a.points, b.points)
    assert any(
        a.points.shape != b.points.shape or not np.array_equal(a.points, b.points)
        for a, b in zip(first, other, strict=True)
    )
    # Representatives are real strands of the source, and wisps are compact.
    source_roots = {tuple(r) for r in strands.roots()}
    spread = np.linalg.norm(strands.roots() - strands.roots().mean(axis=0), axis=1).mean()
    for wisp in first:
        assert wisp.strand_count == 7
        assert all(tuple(r) in source_roots for r in wisp.roots())
        wisp_spread = np.linalg.norm(wisp.roots() - wisp.roots().mean(axis=0), axis=1).mean()
        assert wisp_spread < 0.35 * spread


def _field(points: np.ndarray, lines: np.ndarray, r: float, w: float) -> np.ndarray:
    """The blobby field of infinite straight skeletons along z through ``lines`` (K, 2)."""
    d = np.linalg.norm(points[:, None, :2] - lines[None], axis=2)
    return (w * kernel(d / r)).sum(axis=1)


@pytest.mark.parametrize("weight", [1.0, 2.0])
def test_spacing_radius_closes_the_surface_between_neighbours(weight):
    d = 0.3
    gx, gy = np.meshgrid(np.arange(8) * d, np.arange(8) * d)
    lines = np.c_[gx.ravel(), gy.ravel()]
    z = np.linspace(0, 5, 12)
    points = np.concatenate([np.c_[np.full(12, x), np.full(12, y), z] for x, y in lines])
    strands = Strands(points, np.full(len(lines), 12))
    threshold = 0.5
    radius = closing_radius(strands, weight=weight, threshold=threshold)
    np.testing.assert_allclose(radius, radius_per_spacing(weight, threshold) * d, rtol=1e-9)
    documented = {1.0: 1.094, 2.0: 0.943}[weight]  # r / d in celhair.importers.spacing
    np.testing.assert_allclose(radius, documented * d, rtol=1e-3)
    r = float(radius[0])
    inner = np.arange(2, 6) * d
    midpoints = np.array([[x + d / 2, y, 0] for x in inner for y in inner])
    centres = np.array([[x + d / 2, y + d / 2, 0] for x in inner for y in inner])
    assert (_field(midpoints, lines, r, weight) >= threshold).all()
    assert (_field(centres, lines, r, weight) >= threshold).all()
    # ... and a radius much smaller than the spacing would not close it: the test can fail.
    assert (_field(centres, lines, 0.5 * r, weight) < threshold).all()


def test_hair_with_wisps_and_nodes_through_the_command(tmp_path):
    points, counts = synthetic_strands(2_000, 24, seed=5)
    src = write_hair(tmp_path / "dense.hair", points, counts, thickness=np.full(len(points), 0.01))
    out = tmp_path / "groom.usda"
    result = run_cli("import", src, "-o", out, "--wisps", "20", "--nodes", "8", "--per-wisp", "5")
    assert result.code == 0, result.err
    assert_stage_valid(out)
    skeletons = read_skeletons(open_stage(out))
    assert len(skeletons) == 20
    for sk in skeletons:
        assert list(sk.counts) == [8] * 5
        assert sk.threshold == 0.5
        assert sk.radius.min() > 0.005  # wisps take the spacing radius, not the thin strands' thickness
    tolerance = tmp_path / "tolerance.usda"
    assert run_cli("import", src, "-o", tolerance, "--tolerance", "0.5").code == 0
    assert_stage_valid(tolerance)
    (sk,) = read_skeletons(open_stage(tolerance))
    assert sk.curve_count == 2_000 and sk.node_count < points.shape[0]
    np.testing.assert_allclose(sk.radius, 0.005, rtol=1e-6)  # thickness / 2 without wisps


def test_nodes_and_tolerance_together_are_refused(tmp_path):
    points, counts = synthetic_strands(10, 8)
    src = write_hair(tmp_path / "a.hair", points, counts)
    result = run_cli("import", src, "-o", tmp_path / "g.usda", "--nodes", "4", "--tolerance", "0.1")
    assert result.code == 2 and not (tmp_path / "g.usda").exists()
    result = run_cli("import", src, "-o", tmp_path / "g.usda", "--wisps", "50")
    assert result.code == 2 and len(result.err.strip().splitlines()) == 1 and "only 10 strands" in result.err
    assert not (tmp_path / "g.usda").exists()
