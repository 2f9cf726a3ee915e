"""The cooked mesh in Blender: Blender's own USD importer (``bpy`` from PyPI, in the
``.venv-blender`` that ``make test`` installs) gives it a material with a node
tree whose base colour is the mesh's displayColor, and the ``latlong`` UV map."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
from pxr import UsdGeom

from celhair.fileio import open_stage
from tests.conftest import ROOT, run_cli

BLENDER_PYTHON = ROOT / ".venv-blender" / "bin" / "python"
SCRIPT = Path(__file__).with_name("blender_import.py")
MESH = "/Character/Head/Hair/SideTailCooked/Mesh"


def test_blender_imports_the_cooked_mesh_with_its_colour_and_latlong_uvs(examples_dir, tmp_path):
    assert BLENDER_PYTHON.exists(), f"{BLENDER_PYTHON} is missing: run `make test` (it installs bpy)"
    out = tmp_path / "mesh.usdc"
    res = run_cli(
        "cook", examples_dir / "side-tail" / "shot.usda", "--to", "mesh", "--frames", "1-1",
        "--voxel", "0.003", "-o", out, "--quiet",
    )  # fmt: skip
    assert res.code == 0, res.err
    done = subprocess.run(
        [str(BLENDER_PYTHON), str(SCRIPT), str(out)], capture_output=True, text=True, timeout=300, check=False
    )
    assert done.returncode == 0, done.stderr[-2000:]
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    assert seen["result"] == ["FINISHED"]
    (mesh,) = [m for name, m in seen["meshes"].items() if name.startswith("Mesh")]
    assert mesh["vertices"] > 1000
    assert mesh["material"] == "HairToon"
    assert mesh["nodes"] and "BSDF_PRINCIPLED" in mesh["nodes"]
    stage = open_stage(out)
    colour = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath(MESH)).GetPrimvar("displayColor").Get()
    np.testing.assert_allclose(mesh["base_color"], np.asarray(colour)[0], atol=1e-4)
    assert "latlong" in mesh["uv_maps"]
