"""Figures 16 and 17 on the shipped side tail, and the eq. 28 solvers at sizes
where the paper's dense SVD cannot go."""

from __future__ import annotations

import numpy as np
import pytest

from celhair import memory
from celhair.errors import CelHairError
from celhair.examples.figures import conditioning, figure_16, figure_17
from celhair.sim import balance
from celhair.sim.hair_model import build_model
from celhair.sim.params import DynamicsParams
from tests.conftest import run_cli


@pytest.fixture(scope="module")
def side_tail(tmp_path_factory):
    from celhair.examples import write_example

    folder = tmp_path_factory.mktemp("side-tail")
    write_example("side-tail", folder)
    return folder


def test_figure_17_balanced_stays_unbalanced_sags(side_tail):
    r = figure_17(side_tail)
    assert r["balanced_max_m"] < 1e-4  # 0.1 mm over 1 s
    assert r["unbalanced_max_m"] >= 0.01  # at least 1 cm of sag


def test_figure_16_rings_collapse_without_two_ring_springs(side_tail):
    r = figure_16(side_tail)
    assert r["without_two_ring_max"] > 0.5  # some ring loses half its shape
    assert r["with_two_ring_max"] < 0.5 * r["without_two_ring_max"]
    assert r["without_two_ring_rms"] > 2 * r["with_two_ring_rms"]


def test_no_two_ring_side_tail_runs_on_the_command_line(side_tail, tmp_path):
    """The README's figure 16 comparison used to fail with a rest length of -1.43 m."""
    out = tmp_path / "sim.usdc"
    result = run_cli("sim", side_tail / "shot.usda", "--frames", "1-3", "-o", out, "--no-two-ring")
    assert result.code == 0, result.err
    assert "regularised at tau" in result.out
    paper = run_cli(
        "sim", side_tail / "shot.usda", "--frames", "1-3", "-o", out, "--no-two-ring", "--balance", "paper"
    )
    assert paper.code == 2 and "non-positive rest length" in paper.err


def test_conditioning_before_and_after(side_tail):
    rows = {case: rest for case, *rest in conditioning(side_tail)}
    cond, paper, robust, tau = rows["no two-ring springs"]
    assert cond > 1e6 and tau > 0 and robust <= paper
    cond, paper, robust, tau = rows["two-ring springs"]
    assert cond < 1e6 and tau == 0 and robust == pytest.approx(paper)


def _one_curve(nodes: int, axis: int = 0):
    """One straight curve of ``nodes`` nodes 1 mm apart along ``axis`` (0: horizontal,
    2: hanging down), rooted at its first two nodes."""
    points = np.zeros((nodes, 3))
    points[:, axis] = np.arange(nodes) * (-1e-3 if axis == 2 else 1e-3)
    params = DynamicsParams.defaults().replace(rooted_nodes=2)
    return build_model(points, np.array([nodes]), np.full(nodes, 5e-4), params, np.array([0.0, 0.0, 1.0]))


def test_robust_and_paper_agree_where_both_are_defined():
    g = np.array([0.0, 0.0, -9.80665])
    a, b = _one_curve(12, axis=2), _one_curve(12, axis=2)
    ra = balance.balance_rest_lengths(a, g, method="paper")
    rb = balance.balance_rest_lengths(b, g, method="robust")
    np.testing.assert_allclose(b.rest, a.rest, rtol=1e-9, atol=1e-12)
    assert rb.tau == 0 and rb.relative_residual < 1e-9 and ra.relative_residual < 1e-9


def test_a_10k_node_curve_balances_sparsely_and_the_dense_paper_solve_is_refused():
    """10,000 nodes made the dense SVD ask for ~985 GiB; the sparse solve needs little."""
    g = np.array([0.0, 0.0, -9.80665])
    model = _one_curve(10_000)
    assert balance.dense_balance_bytes(model) > 100 * 2**30
    with pytest.raises(CelHairError, match="GiB"):
        balance.balance_rest_lengths(model, g, method="paper")
    report = balance.balance_rest_lengths(model, g)
    assert np.isfinite(model.rest).all() and report.min_rest_ratio >= balance.REST_FLOOR


def _superlu_rest_lengths(model, g):
    """Rest lengths by the sparse LU path the banded solve replaced (SuperLU on A A^T + mu I,
    the same tau ladder and floor), skeleton by skeleton: the reference it must match."""
    from scipy import sparse
    from scipy.sparse.linalg import splu

    k = np.where(model.stiffness > 0, model.stiffness, 1.0)
    tension = np.zeros(model.springs.shape[0])
    for masses, springs in balance.skeleton_parts(model):
        A, b = balance._sparse_system(model, g, masses, springs)
        normal = (A @ A.T).tocsc()
        sigma_max2 = float(abs(normal).sum(axis=1).max())
        for tau in balance.TAU_LADDER:
            matrix = (
                normal + tau * tau * sigma_max2 * sparse.identity(normal.shape[0], format="csc")
            ).tocsc()
            try:
                lu = splu(
                    matrix, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True}
                )
            except RuntimeError:
                continue
            t = A.T @ lu.solve(b)
            if tau == 0.0:
                for _ in range(balance.REFINEMENTS):
                    t += A.T @ lu.solve(b - A @ t)
            rest = model.lengths[springs] - t / k[springs]
            if np.isfinite(t).all() and (rest >= balance.REST_FLOOR * model.lengths[springs]).all():
                break
        tension[springs] = t
    return model.lengths - tension / k


@pytest.mark.parametrize("two_ring", [True, False], ids=["two-ring", "no-two-ring"])
def test_banded_solve_gives_the_sparse_lu_rest_lengths_on_the_side_tail(side_tail, two_ring):
    """Within 1e-6 of each spring's length of the SuperLU path (measured: 2e-8 without
    two-ring springs, at tau 1e-4; 2e-13 with them), and of the paper's dense SVD where
    that is defined (two-ring springs, tau 0)."""
    from celhair.fileio import open_stage
    from celhair.schemas.skeleton import read_prim, skeleton_prims
    from celhair.sim.params import read_params

    stage = open_stage(side_tail / "groom.usda")
    prims = list(skeleton_prims(stage))
    assert prims
    for prim in prims:
        params = read_params(prim).replace(two_ring_springs=two_ring)
        sk = read_prim(prim)
        g = np.array([0.0, 0.0, -params.gravity])

        def model(sk=sk, params=params):
            return build_model(sk.points, sk.counts, sk.radius, params, np.array([0.0, 0.0, 1.0]))

        banded = model()
        report = balance.balance_rest_lengths(banded, g)
        reference = _superlu_rest_lengths(model(), g)
        np.testing.assert_allclose(banded.rest, reference, rtol=0, atol=1e-6 * banded.lengths.max())
        assert np.abs(banded.rest - reference).max() <= 1e-6 * banded.lengths.min()
        if two_ring:
            paper = model()
            balance.balance_rest_lengths(paper, g, method="paper")
            assert report.tau == 0.0
            assert np.abs(banded.rest - paper.rest).max() <= 1e-9 * banded.lengths.min()
        else:
            assert report.tau > 0.0


def test_a_20k_node_curve_balances_in_bands_as_narrow_as_a_short_one():
    """Memory linear in the nodes: the band of A A^T does not widen with the length, so
    the factor of 20,000 nodes is 20 times that of 1,000 (100,000 and 1,000,000 nodes
    are in benchmarks/bench_scaling.py)."""
    g = np.array([0.0, 0.0, -9.80665])
    short, long = _one_curve(1_000, axis=2), _one_curve(20_000, axis=2)
    bands = []
    for model in (short, long):
        masses, springs = np.arange(model.positions.shape[0]), np.arange(model.springs.shape[0])
        A, _ = balance._sparse_system(model, g, masses, springs)
        bands.append(balance.BandedNormalEquations(A))
    assert bands[0].bandwidth == bands[1].bandwidth <= balance.BANDWIDTH_PER_NODE
    assert bands[1].factor_bytes() < 21 * bands[0].factor_bytes()
    report = balance.balance_rest_lengths(long, g)
    assert np.isfinite(long.rest).all() and report.min_rest_ratio >= balance.REST_FLOOR


def test_a_banded_factor_past_the_memory_limit_is_refused_with_the_number(monkeypatch):
    g = np.array([0.0, 0.0, -9.80665])
    monkeypatch.setattr(memory, "limit_bytes", lambda: 2**20)
    refused = r"2000 nodes \(A A\^T\) needs [0-9.]+ GiB of memory, more than the 0.000977 GiB"
    with pytest.raises(CelHairError, match=refused):
        balance.balance_rest_lengths(_one_curve(2_000), g)
