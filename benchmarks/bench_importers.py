"""``celhair import`` of 10,000 strands x 16 points (a synthetic .hair written by the
test helper) to a groom, with and without clustering into 50 wisps.

Baseline, measured in the same run: a straightforward per-strand Python loop
doing the same job (slice each strand out of the file, resample it with
``np.interp``, hand the result to the same skeleton writer and export).
Reported as ratios (> 1: faster than the baseline) plus the seconds, so the
"under 1 s without clustering" target can be read off this machine. The
import's own default radius (from strand spacing) is work the baseline does
not do; ``read_and_resample`` compares like with like (a given radius, no
writing), the others time the whole command's work.
"""

from __future__ import annotations

import struct
import tempfile
from pathlib import Path

import numpy as np
from pxr import Sdf

from benchmarks.common import best_of, ratio
from celhair.importers.groom import write_groom
from celhair.importers.pipeline import ImportOptions, build_groom
from celhair.schemas.skeleton import Skeletons, write_skeletons
from tests.importers.hair_files import synthetic_strands, write_hair

STRANDS, POINTS, NODES, WISPS = 10_000, 16, 12, 50


def _import(src: Path, out: Path, **options) -> None:
    groom, _ = build_groom(src, ImportOptions(nodes=NODES, **options))
    write_groom(groom, out)


def _baseline_nodes(src: Path) -> np.ndarray:
    """Per-strand loop: parse each strand and resample it by arc length."""
    data = src.read_bytes()
    strands, _points, _flags = struct.unpack_from("<III", data, 4)
    segments = struct.unpack_from(f"<{strands}H", data, 128)
    offset = 128 + 2 * strands
    nodes = []
    for seg in segments:
        n = seg + 1
        pts = np.frombuffer(data, dtype="<f4", count=3 * n, offset=offset).reshape(n, 3).astype(np.float64)
        offset += 12 * n
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        t = np.linspace(0.0, s[-1], NODES)
        nodes.append(np.stack([np.interp(t, s, pts[:, k]) for k in range(3)], axis=1))
    return np.concatenate(nodes)


def _baseline(src: Path, out: Path) -> None:
    """The per-strand loop, then the same skeleton writer and export."""
    points = _baseline_nodes(src)
    strands = points.shape[0] // NODES
    layer = Sdf.Layer.CreateAnonymous("baseline.usda")
    sk = Skeletons(
        "/Character/Head/Hair/Strands",
        points,
        np.full(strands, NODES),
        np.full(len(points), 0.5),
        np.ones(len(points)),
    )
    write_skeletons(layer, [sk])
    layer.Export(str(out))


def run() -> dict:
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        points, counts = synthetic_strands(STRANDS, POINTS, seed=1)
        src = write_hair(folder / "bench.hair", points, counts)
        results = {
            "read_and_resample": {
                "baseline_per_strand_loop_s": round(best_of(lambda: _baseline_nodes(src)), 4),
                # The same work as the baseline: a given radius, no spacing estimate.
                "import_without_writing_s": round(
                    best_of(lambda: build_groom(src, ImportOptions(nodes=NODES, radius=0.5))), 4
                ),
                "import_without_writing_spacing_radius_s": round(
                    best_of(lambda: build_groom(src, ImportOptions(nodes=NODES))), 4
                ),
            }
        }
        part = results["read_and_resample"]
        part["ratio"] = round(ratio(part["baseline_per_strand_loop_s"], part["import_without_writing_s"]), 2)
        for suffix in ("usda", "usdc"):
            out = folder / f"groom.{suffix}"
            baseline = best_of(lambda out=out: _baseline(src, out))
            plain = best_of(lambda out=out: _import(src, out))
            wisps = best_of(lambda out=out: _import(src, out, wisps=WISPS))
            results[suffix] = {
                "baseline_per_strand_loop_and_write_s": round(baseline, 4),
                "import_s": round(plain, 4),
                "import_wisps_s": round(wisps, 4),
                "import_vs_baseline": round(ratio(baseline, plain), 2),
                "import_wisps_vs_baseline": round(ratio(baseline, wisps), 2),
                "under_1s_without_clustering": plain < 1.0,
            }
    return {"strands": STRANDS, "points_per_strand": POINTS, "nodes": NODES, "wisps": WISPS, **results}
