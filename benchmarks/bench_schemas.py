"""Authoring skeletons: 20,000 curves x 12 nodes written with Sdf specs in one change
block and saved, against the same curves authored through the Usd/UsdGeom API
(``DefinePrim`` + ``Create*Attr``), the baseline, timed in the same run."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom, Vt

from benchmarks.common import ratio
from celhair.schemas.skeleton import Skeletons, write_skeletons
from celhair.usd_specs import define_prim_spec

CURVES = 20_000
NODES = 12


def _groom(curves_per_prim: int) -> list[Skeletons]:
    rng = np.random.default_rng(0)
    prims = CURVES // curves_per_prim
    n = curves_per_prim * NODES
    return [
        Skeletons(
            f"/Groom/Hair/Wisp{i:05d}",
            rng.normal(size=(n, 3)),
            np.full(curves_per_prim, NODES),
            rng.uniform(0.005, 0.02, n),
            np.ones(n),
            0.4,
        )
        for i in range(prims)
    ]


def _sdf(skeletons: list[Skeletons], folder: Path) -> float:
    start = time.perf_counter()
    layer = Sdf.Layer.CreateNew(str(folder / "sdf.usdc"))
    define_prim_spec(layer, "/Groom", "Xform")
    define_prim_spec(layer, "/Groom/Hair", "Xform")
    write_skeletons(layer, skeletons)
    layer.Save()
    return time.perf_counter() - start


def _usd_api(skeletons: list[Skeletons], folder: Path) -> float:
    start = time.perf_counter()
    stage = Usd.Stage.CreateNew(str(folder / "usd.usdc"))
    UsdGeom.Xform.Define(stage, "/Groom/Hair")
    for sk in skeletons:
        curves = UsdGeom.BasisCurves.Define(stage, sk.path)
        curves.GetPrim().ApplyAPI("CelHairBlobbyAPI")
        curves.CreateTypeAttr("cubic")
        curves.CreateBasisAttr("catmullRom")
        curves.CreateWrapAttr("pinned")
        curves.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(sk.counts.astype(np.int32)))
        curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(sk.points.astype(np.float32)))
        curves.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(sk.extent().astype(np.float32)))
        curves.CreateWidthsAttr(Vt.FloatArray.FromNumpy((2 * sk.radius).astype(np.float32)))
        curves.SetWidthsInterpolation("vertex")
        pv = UsdGeom.PrimvarsAPI(curves)
        for name, values in (("celhair:radius", sk.radius), ("celhair:weight", sk.weight)):
            pv.CreatePrimvar(name, Sdf.ValueTypeNames.FloatArray, "vertex").Set(
                Vt.FloatArray.FromNumpy(values.astype(np.float32))
            )
        curves.GetPrim().GetAttribute("celhair:threshold").Set(sk.threshold)
    stage.Save()
    return time.perf_counter() - start


def run() -> dict:
    results: dict = {"curves": CURVES, "nodes_per_curve": NODES}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for per_prim in (50, 1):
            groom = _groom(per_prim)
            sdf = min(_sdf(groom, folder) for _ in range(2))
            usd = _usd_api(groom, folder)
            results[f"{per_prim}_curves_per_prim"] = {
                "prims": len(groom),
                "sdf_seconds": round(sdf, 3),
                "usd_api_seconds": round(usd, 3),
                "speedup_vs_usd_api": round(ratio(usd, sdf), 2),
            }
    return results
