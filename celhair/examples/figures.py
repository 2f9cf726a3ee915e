"""The paper's figures 16 and 17 measured on the shipped side-tail example.

Figure 17 (balanced rest lengths): with the head still (the groom alone, no head
animation), nodes of the balanced tail stay where they were authored, while the
unbalanced tail sags under gravity. Figure 16 (two-ring springs): without the
springs to the node after next, the auxiliary rings of every node twist and
collapse as the head sways; with them they keep their shape. Ring distortion is
the RMS (and the largest) relative change of the distances between the nine
masses of each node, at the last frame.

The eq. 28 conditioning of the same example is printed beside figure 16: per
skeleton condition number of A and the fraction of springs compressed at rest,
for the paper's pseudo-inverse and the robust default.

Run one figure with::

    python -m celhair.examples.figures 17
    python -m celhair.examples.figures 16
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

FRAMES = (1, 25)  # one second at 24 fps


def _example(folder: Path) -> Path:
    from celhair.examples import write_example

    if not (folder / "shot.usda").is_file():
        write_example("side-tail", folder)
    return folder


def _run(stage_path: Path, **overrides):
    from celhair.fileio import open_stage
    from celhair.sim.simulation import Simulation

    sim = Simulation(open_stage(stage_path), *FRAMES, overrides=overrides, file=str(stage_path))
    result = sim.run()
    return sim, result


def _max_displacement(result) -> float:
    return max(float(np.linalg.norm(p - p[0], axis=2).max()) for p in result.points.values())


def ring_distortion(sim) -> tuple[float, float]:
    """(RMS, largest) relative change of the distances between each node's nine masses."""
    from celhair.sim.hair_model import PER_NODE

    changes = []
    pairs = np.triu_indices(PER_NODE, 1)
    for ps in sim.prims:
        n = ps.model.node_count
        now = ps.x.T.reshape(n, PER_NODE, 3)
        rest = ps.model.positions.reshape(n, PER_NODE, 3)
        d = np.linalg.norm(now[:, pairs[0]] - now[:, pairs[1]], axis=2)
        d0 = np.linalg.norm(rest[:, pairs[0]] - rest[:, pairs[1]], axis=2)
        changes.append(((d - d0) / d0).ravel())
    rel = np.concatenate(changes)
    return float(np.sqrt((rel**2).mean())), float(np.abs(rel).max())


def figure_17(folder: Path) -> dict[str, float]:
    """Largest node displacement (m) over 1 s with the head still, balanced and not."""
    groom = _example(folder) / "groom.usda"
    return {
        "balanced_max_m": _max_displacement(_run(groom)[1]),
        "unbalanced_max_m": _max_displacement(_run(groom, balance_rest_lengths=False)[1]),
    }


def figure_16(folder: Path) -> dict[str, float]:
    """Ring distortion after 1 s of the shot's head motion, with and without two-ring springs."""
    shot = _example(folder) / "shot.usda"
    out = {}
    for name, two_ring in (("with", True), ("without", False)):
        rms, worst = ring_distortion(_run(shot, two_ring_springs=two_ring)[0])
        out[f"{name}_two_ring_rms"], out[f"{name}_two_ring_max"] = rms, worst
    return out


def conditioning(folder: Path) -> list[tuple[str, float, float, float, float]]:
    """(case, largest condition number, compressed fraction paper, compressed fraction
    robust, robust tau) for the side tail with and without two-ring springs."""
    from celhair.fileio import open_stage
    from celhair.schemas.skeleton import read_prim, skeleton_prims
    from celhair.sim import balance
    from celhair.sim.hair_model import build_model
    from celhair.sim.params import read_params

    stage = open_stage(_example(folder) / "groom.usda")
    rows = []
    for two_ring in (True, False):
        conds, paper_compressed = [], []
        robust_compressed, taus = [], []
        for prim in skeleton_prims(stage):
            params = read_params(prim).replace(two_ring_springs=two_ring)
            sk = read_prim(prim)
            g = np.array([0.0, 0.0, -params.gravity])
            model = build_model(sk.points, sk.counts, sk.radius, params, np.array([0.0, 0.0, 1.0]))
            for masses, springs in balance.skeleton_parts(model):
                A, b = balance._skeleton_system(model, g, masses, springs)
                s = np.linalg.svd(A, compute_uv=False)
                conds.append(s[0] / s[-1])
                paper_compressed.append(float((balance.pseudo_inverse_solve(A, b) < 0).mean()))
            report = balance.balance_rest_lengths(model, g)
            robust_compressed.append(report.compressed_fraction)
            taus.append(report.tau)
        case = "two-ring springs" if two_ring else "no two-ring springs"
        rows.append(
            (case, max(conds), float(np.mean(paper_compressed)), float(np.mean(robust_compressed)), max(taus))
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m celhair.examples.figures",
        description="Measure the paper's figure 16 or 17 on the shipped side-tail example.",
        epilog="example:\n  python -m celhair.examples.figures 17",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("figure", choices=("16", "17"), help="which figure")
    parser.add_argument("--example", default=None, help="side-tail folder to use (default: a fresh one)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(args.example) if args.example else Path(scratch)
        if args.figure == "17":
            r = figure_17(folder)
            print(
                "figure 17, head still for 1 s: balanced nodes move at most "
                f"{1000 * r['balanced_max_m']:.3g} mm, "
                f"unbalanced ones sag up to {100 * r['unbalanced_max_m']:.3g} cm"
            )
        else:
            r = figure_16(folder)
            print(
                f"figure 16, 1 s of head sway: auxiliary-ring distortion RMS {r['with_two_ring_rms']:.3g} "
                f"(max {r['with_two_ring_max']:.3g}) with two-ring springs, {r['without_two_ring_rms']:.3g} "
                f"(max {r['without_two_ring_max']:.3g}) without"
            )
            for case, cond, paper, robust, tau in conditioning(folder):
                print(
                    f"eq. 28, {case}: largest condition number {cond:.3g}; springs compressed at rest "
                    f"{100 * paper:.3g} % (paper pseudo-inverse), {100 * robust:.3g} % (robust, tau {tau:g})"
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
