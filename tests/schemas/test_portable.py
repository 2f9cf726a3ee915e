"""Stock USD without the celhair plugin still reads the hair as curves with all
their values: a subprocess whose plugin path lacks celhair opens what we wrote."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np

from celhair.fileio import open_stage
from celhair.schemas import PLUGIN_DIR
from celhair.schemas.skeleton import read_skeletons

READER = textwrap.dedent(
    """
    import json, sys
    from pxr import Plug, Usd, UsdGeom
    assert not any(p.name == "celHair" for p in Plug.Registry().GetAllPlugins()), "plugin leaked in"
    stage = Usd.Stage.Open(sys.argv[1])
    out = {}
    for prim in stage.Traverse():
        if prim.GetTypeName() != "BasisCurves":
            continue
        curves = UsdGeom.BasisCurves(prim)
        pv = UsdGeom.PrimvarsAPI(prim)
        radius, weight = pv.GetPrimvar("celhair:radius"), pv.GetPrimvar("celhair:weight")
        out[str(prim.GetPath())] = {
            "type": curves.GetTypeAttr().Get(), "basis": curves.GetBasisAttr().Get(),
            "wrap": curves.GetWrapAttr().Get(),
            "counts": list(curves.GetCurveVertexCountsAttr().Get()),
            "points": [list(p) for p in curves.GetPointsAttr().Get()],
            "extent": [list(p) for p in curves.GetExtentAttr().Get()],
            "widths": list(curves.GetWidthsAttr().Get()),
            "widths_interp": curves.GetWidthsInterpolation(),
            "radius": list(radius.Get()), "radius_interp": radius.GetInterpolation(),
            "weight": list(weight.Get()), "weight_interp": weight.GetInterpolation(),
            "threshold": prim.GetAttribute("celhair:threshold").Get(),
            "valid_topology": curves.ComputeInterpolationForSize(len(radius.Get()), 0),
        }
    print(json.dumps(out))
    """
)


def test_curves_read_back_without_the_plugin(examples_dir):
    path = examples_dir / "side-tail" / "groom.usda"
    env = {k: v for k, v in os.environ.items() if k != "PXR_PLUGINPATH_NAME"}
    result = subprocess.run(
        [sys.executable, "-c", READER, str(path)], capture_output=True, text=True, env=env, check=True
    )
    seen = json.loads(result.stdout)
    (expected,) = read_skeletons(open_stage(path))
    got = seen[expected.path]
    assert (got["type"], got["basis"], got["wrap"]) == ("cubic", "catmullRom", "pinned")
    assert got["counts"] == expected.counts.tolist()
    np.testing.assert_allclose(got["points"], expected.points, atol=1e-7)
    np.testing.assert_allclose(got["radius"], expected.radius, atol=1e-9)
    np.testing.assert_allclose(got["weight"], expected.weight, atol=1e-9)
    np.testing.assert_allclose(got["widths"], 2 * expected.radius, rtol=1e-6)
    assert got["radius_interp"] == got["weight_interp"] == got["widths_interp"] == "vertex"
    assert got["valid_topology"] == "vertex"
    assert got["threshold"] == expected.threshold
    extent = np.array(got["extent"])
    assert (extent[0] <= expected.points.min(axis=0)).all() and (
        extent[1] >= expected.points.max(axis=0)
    ).all()
    assert str(PLUGIN_DIR) not in env.get("PXR_PLUGINPATH_NAME", "")


STOCK_VALIDATION = textwrap.dedent(
    """
    import json, sys
    from pxr import Usd, UsdValidation
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    errors = UsdValidation.ValidationContext(validators).Validate(Usd.Stage.Open(sys.argv[1]))
    print(json.dumps({"validators": len(validators),
                      "errors": [f"{e.GetName()}: {e.GetMessage()}" for e in errors]}))
    """
)


def test_stock_validators_pass_with_the_celhair_env_line(examples_dir):
    """A session that never imports celhair, with only what `celhair env` prints,
    finds the schema and the CelHairToon definition: USD's validators report nothing."""
    from celhair.schemas import plugin_environment

    base = {k: v for k, v in os.environ.items() if not k.startswith("PXR_")}
    for name in ("groom.usda", "shot.usda"):
        path = examples_dir / "side-tail" / name
        runs = {}
        for label, env in (("bare", base), ("celhair env", {**base, **plugin_environment()})):
            result = subprocess.run(
                [sys.executable, "-c", STOCK_VALIDATION, str(path)],
                capture_output=True,
                text=True,
                env=env,
                check=True,
            )
            runs[label] = json.loads(result.stdout.strip().splitlines()[-1])
        # Without the env line the toon shader is unknown (the check can fail) ...
        assert any("CelHairToon" in e for e in runs["bare"]["errors"])
        # ... with it, every stock validator passes.
        assert runs["celhair env"]["validators"] >= 30
        assert runs["celhair env"]["errors"] == [], runs["celhair env"]["errors"]
