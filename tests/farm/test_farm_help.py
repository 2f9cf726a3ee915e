"""Every farm subcommand's --help: each flag of the local command and the farm's,
each real default shown once, an example."""

from __future__ import annotations

import re

import pytest

from tests.conftest import run_cli

FARM_FLAGS = ("--frames", "--scheduler", "--workers", "--retries", "--logs", "--opencue", "--openjd")


@pytest.mark.parametrize(
    "command, local_flags",
    [
        ("render", ("--res", "--spp", "--camera", "--png", "--aov", "--overwrite", "--sim", "--chunk")),
        ("cook", ("--to", "--voxel", "--mode", "--samples", "--sim", "--chunk")),
        ("sim", ("--integrator", "--time-step", "--no-balance", "--wisp-stiffness")),
        ("gather", ()),
    ],
)
def test_farm_help_lists_the_local_and_farm_flags_with_each_default_once(command, local_flags):
    result = run_cli("farm", command, "--help")
    assert result.code == 0, result.err
    text = re.sub(r"\s+", " ", result.out)
    assert "default: None" not in text and "default: False" not in text
    for entry in re.split(r" (?=--?[a-z])", text):
        assert entry.count("(default") <= 1, entry
    assert "example" in result.out
    for flag in local_flags + (FARM_FLAGS if command != "gather" else ()):
        assert flag in result.out, flag
    if command == "render":
        assert "--retries RETRIES re-runs of a chunk" in text and "(default: 2)" in text
        assert "--chunk CHUNK frames per task" in text and "(default: 4)" in text
