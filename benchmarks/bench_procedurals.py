"""Procedurals benchmark: field evaluations per second, mesh cooking, and how far
the paper's closest-point method puts the surface from the exact one.

- ``field``: f at 1 M points drawn uniformly in the side-tail groom's span-box
  bounds, ``exact`` and ``paper`` distance (Curve primitive) and paper mode
  (paper distance, Span primitive), on 1 and 2 threads. Ratios against paper mode
  on 1 thread; the numpy oracle of the tests (brute force, no culling) on 2000
  points is a second baseline.
- ``cook``: ``cook_mesh_frame`` at 1 mm voxels on side-tail frames 1-3 against a
  dense lattice evaluation (every lattice point exact) followed by the same
  marching cubes, in the same run.
- ``surface``: on both example grooms, the exact field's surface vertices (1 mm
  marching cubes, projected onto f = 0 by Newton steps along grad f) are moved
  onto the paper-distance field's surface the same way; the distance moved,
  relative to the radius of the nearest skeleton node, is reported as its maximum
  and 99th percentile, for both primitive choices.
- ``build``: the full-head benchmark groom's field (1,200 skeletons x 12 nodes),
  built from scratch on 1 thread and on all, and rebuilt from the previous field
  after one skeleton's drag (``with_changed_curves``), for the bare BlobbyField and
  the renderer's HairLayer; ratios against the from-scratch build on all threads,
  and against 1 M field evaluations near the hair (a baseline that does not move
  with the build code).
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from pxr import Usd

from benchmarks.common import best_of, ratio
from celhair.examples import write_example
from celhair.fileio import open_stage
from celhair.procedurals.cook import cook_mesh_frame
from celhair.procedurals.field import Field

POINTS = 1_000_000


def _stage(name: str, folder: Path) -> Usd.Stage:
    write_example(name, folder / name)
    return open_stage(folder / name / "groom.usda")


def _field_rates(stage: Usd.Stage) -> dict:
    base = Field.from_stage(stage, Usd.TimeCode.Default())
    lo, hi = base.bounds()
    points = np.random.default_rng(0).uniform(lo, hi, (POINTS, 3)).astype(np.float32)
    configs = {
        "exact": dict(distance="exact", primitive="curve"),
        "paper_distance": dict(distance="paper", primitive="curve"),
        "paper_mode": dict(distance="paper", primitive="span"),
    }
    seconds = {}
    for name, kw in configs.items():
        for threads in (1, 2):
            field = Field.from_stage(stage, Usd.TimeCode.Default(), threads=threads, **kw)
            seconds[f"{name}_{threads}t"] = best_of(lambda f=field: f.value(points), repeat=3)
    # The tests' numpy oracle: every span, no culling.
    from tests.procedurals import oracle

    a = base.arrays
    coef, curve = oracle.spans(a["points"], a["counts"], a["radius"], a["weight"], base.spline)
    sub = points[:2000].astype(np.float64)
    start = time.perf_counter()
    oracle.field(sub, coef, curve, base.threshold)
    oracle_rate = len(sub) / (time.perf_counter() - start)
    baseline = seconds["paper_mode_1t"]
    return {
        "points": POINTS,
        "spans": base.span_count,
        "evals_per_second": {k: POINTS / v for k, v in seconds.items()},
        "ratio_vs_paper_mode_1t": {k: ratio(baseline, v) for k, v in seconds.items()},
        "numpy_oracle_evals_per_second": oracle_rate,
        "exact_2t_ratio_vs_numpy_oracle": (POINTS / seconds["exact_2t"]) / oracle_rate,
    }


def _dense_frame(field: Field, voxel: float) -> int:
    from skimage.measure import marching_cubes

    lo, hi = field.bounds()
    origin = lo - voxel
    shape = tuple(int(np.ceil((hi[k] - lo[k]) / voxel)) + 3 for k in range(3))
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).reshape(-1, 3)
    volume = field.value((origin + idx * voxel).astype(np.float32)).reshape(shape)
    verts, _, _, _ = marching_cubes(volume, 0.0, spacing=(voxel,) * 3)
    return len(verts)


def _cook(folder: Path) -> dict:
    write_example("side-tail", folder / "cook")
    stage = open_stage(folder / "cook" / "shot.usda")
    frames = [1, 2, 3]
    fields = [Field.from_stage(stage, f, threads=2) for f in frames]
    start, cpu = time.perf_counter(), time.process_time()
    vertices = [len(cook_mesh_frame(f, 0.001, 2).points) for f in fields]
    per_frame = (time.perf_counter() - start) / len(frames)
    cpu_per_frame = (time.process_time() - cpu) / len(frames)
    start = time.perf_counter()
    _dense_frame(fields[0], 0.001)
    dense = time.perf_counter() - start
    return {
        "voxel_m": 0.001,
        "seconds_per_frame": per_frame,
        "cpu_seconds_per_frame": cpu_per_frame,  # both threads summed (a free 2-core machine halves it)
        "vertices_per_frame": int(np.mean(vertices)),
        "dense_lattice_seconds_per_frame": dense,
        "ratio_vs_dense": ratio(dense, per_frame),
    }


def _project(field: Field, points: np.ndarray, steps: int = 6) -> tuple[np.ndarray, np.ndarray]:
    p = points.astype(np.float64)
    for _ in range(steps):
        f, g = field.value_grad(p.astype(np.float32))
        g = g.astype(np.float64)
        n2 = np.maximum((g * g).sum(axis=1), 1e-12)
        p = p - (f / n2)[:, None] * g
    return p, field.value(p.astype(np.float32))


def _surface(stage: Usd.Stage, name: str) -> dict:
    from scipy.spatial import cKDTree

    out = {}
    for primitive in ("curve", "span"):
        exact = Field.from_stage(stage, Usd.TimeCode.Default(), distance="exact", primitive=primitive)
        paper = Field.from_stage(stage, Usd.TimeCode.Default(), distance="paper", primitive=primitive)
        surface, residual = _project(exact, cook_mesh_frame(exact, 0.001).points)
        keep = np.abs(residual) < 1e-4
        moved, residual_p = _project(paper, surface[keep])
        converged = np.abs(residual_p) < 1e-4
        a = exact.arrays
        _, nearest = cKDTree(a["points"]).query(surface[keep])
        rel = np.linalg.norm(moved - surface[keep], axis=1) / a["radius"][nearest]
        rel = rel[converged]
        out[primitive] = {
            "surface_points": int(keep.sum()),
            "not_converged": int((~converged).sum()),
            "max_over_radius": float(rel.max()),
            "p99_over_radius": float(np.percentile(rel, 99)),
            "median_over_radius": float(np.median(rel)),
        }
    return out


def _build(folder: Path) -> dict:
    from benchmarks.bench_render import full_head_groom
    from celhair._core import procedurals as core
    from celhair._core import render as render_core
    from celhair.render.renderer import build_layer, changed_curves, rebuild_layer
    from celhair.render.scene import read_scene

    (folder / "full-head").mkdir()
    shot = full_head_groom(folder / "full-head")
    (hair,) = read_scene(open_stage(shot), 1.0, file=str(shot)).hair
    args = (hair.points, hair.counts, hair.radius, hair.weight, hair.threshold, hair.spline)
    dragged = dataclasses.replace(hair, points=hair.points.copy())
    first = int(np.sum(hair.counts[:600]))
    dragged.points[first + 4 : first + 9] += np.float32(0.005)  # skeleton 600's middle nodes
    changed = changed_curves(hair, dragged)
    assert changed is not None and changed.tolist() == [600]
    new_args = (dragged.points, dragged.counts, dragged.radius, dragged.weight, dragged.threshold)
    field = core.BlobbyField(*args)
    layer = build_layer(hair, "lipschitz")
    rng = np.random.default_rng(0)
    points = hair.points[rng.integers(0, len(hair.points), 1_000_000)]
    points = (points + rng.normal(0.0, 0.01, points.shape)).astype(np.float32)
    seconds = {
        "field_scratch_1_thread": best_of(lambda: core.BlobbyField(*args, threads=1)),
        "field_scratch": best_of(lambda: core.BlobbyField(*args)),
        "field_one_skeleton_dragged": best_of(lambda: field.with_changed_curves(*new_args, changed)),
        "layer_scratch": best_of(lambda: build_layer(dragged, "lipschitz")),
        "layer_one_skeleton_dragged": best_of(lambda: rebuild_layer(layer, dragged, changed)),
        "evaluate_1M_points": best_of(lambda: field.value(points)),
    }
    assert isinstance(layer, render_core.HairLayer)
    base = seconds["field_scratch"]
    return {
        "spans": int(field.span_count),
        "seconds": seconds,
        "speedup_over_field_scratch": {k: ratio(base, v) for k, v in seconds.items()},
        "over_evaluate_1M_points": {k: v / seconds["evaluate_1M_points"] for k, v in seconds.items()},
        "load_average": os.getloadavg()[0],
    }


def run() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        side_tail = _stage("side-tail", folder)
        split_merge = _stage("split-merge", folder)
        return {
            "build": _build(folder),
            "field": _field_rates(side_tail),
            "cook": _cook(folder),
            "paper_vs_exact_surface": {
                "side-tail": _surface(side_tail, "side-tail"),
                "split-merge": _surface(split_merge, "split-merge"),
            },
        }
