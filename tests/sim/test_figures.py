"""Figures 16 and 17 on the shipped side tail, and the eq. 28 solvers at sizes
where the paper's dense SVD cannot go."""

from __future__ import annotations

import numpy as np
import pytest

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
