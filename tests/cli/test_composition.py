"""Stages that compose badly: a missing, non-USD or self-referencing sublayer is one
line naming the layer in every command that reads the stage; a shot with no
skeletons is reported by the commands that need them."""

from __future__ import annotations

import shutil

import pytest
from pxr import Sdf

from tests.conftest import run_cli

COMMANDS = {
    "info": lambda shot, out: ("info", shot),
    "validate": lambda shot, out: ("validate", shot),
    "render": lambda shot, out: (
        "render",
        shot,
        "-o",
        out / "r.####.exr",
        "--frames",
        "1",
        "--res",
        "16x9",
        "-q",
    ),
    "sim": lambda shot, out: ("sim", shot, "--frames", "1-2", "-o", out / "s.usdc", "-q"),
    "cook": lambda shot, out: ("cook", shot, "--to", "curves", "-o", out / "c.usda"),
    "import": lambda shot, out: ("import", shot, "-o", out / "g.usda"),
}


def _add_sublayer(shot, entry):
    layer = Sdf.Layer.FindOrOpen(str(shot))
    layer.subLayerPaths.append(entry)
    layer.Save()


def _missing_groom(folder):
    (folder / "groom.usda").unlink()
    return "groom.usda"


def _missing_sublayer(folder):
    _add_sublayer(folder / "shot.usda", "./nowhere.usda")
    return "nowhere.usda"


def _non_usd_sublayer(folder):
    (folder / "notes.usda").write_text("these are notes, not USD\n")
    _add_sublayer(folder / "shot.usda", "./notes.usda")
    return "notes.usda"


def _self_sublayer(folder):
    _add_sublayer(folder / "shot.usda", "./shot.usda")
    return "sublayers itself"


def _two_layer_cycle(folder):
    _add_sublayer(folder / "groom.usda", "./shot.usda")
    return "sublayers itself"


CASES = {
    "missing groom": _missing_groom,
    "missing sublayer": _missing_sublayer,
    "non-USD sublayer": _non_usd_sublayer,
    "self sublayer": _self_sublayer,
    "two-layer cycle": _two_layer_cycle,
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_composition_errors_are_one_line_naming_the_layer(examples_dir, tmp_path, case):
    folder = tmp_path / "side-tail"
    shutil.copytree(examples_dir / "side-tail", folder)
    word = CASES[case](folder)
    for name, args in COMMANDS.items():
        out = tmp_path / f"out-{name}"
        out.mkdir()
        result = run_cli(*args(folder / "shot.usda", out))
        lines = [line for line in result.err.splitlines() if line.strip()]
        assert result.code == 2, (name, result.code, result.err)
        assert len(lines) == 1 and word in lines[0] and "Traceback" not in result.err, (name, result.err)
        assert list(out.iterdir()) == [], name


def test_a_shot_without_skeletons_is_reported(tmp_path):
    shot = tmp_path / "empty.usda"
    layer = Sdf.Layer.CreateNew(str(shot))
    Sdf.CreatePrimInLayer(layer, "/World").specifier = Sdf.SpecifierDef
    layer.Save()
    for name in ("sim", "cook"):
        out = tmp_path / f"out-{name}"
        out.mkdir()
        result = run_cli(*COMMANDS[name](shot, out))
        assert result.code == 2 and "skeleton" in result.err and len(result.err.strip().splitlines()) == 1, (
            name,
            result.err,
        )
