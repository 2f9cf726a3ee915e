"""``celhair import`` as a command: help, format detection errors, no partial output."""

from __future__ import annotations

import json

import numpy as np

from tests.conftest import run_cli
from tests.importers.hair_files import synthetic_strands, write_hair


def test_help_lists_every_flag_with_an_example():
    result = run_cli("import", "--help")
    assert result.code == 0
    for flag in (
        "--output",
        "--nodes",
        "--tolerance",
        "--wisps",
        "--per-wisp",
        "--seed",
        "--radius",
        "--weight",
        "--threshold",
        "--up",
        "--source-up",
        "--scale",
    ):
        assert flag in result.out, flag
    assert "examples:" in result.out and "Godette_vrm_v4.vrm" in result.out
    assert "default: None" not in result.out


def test_plain_gltf_without_spring_bones(tmp_path):
    src = tmp_path / "plain.gltf"
    src.write_text(json.dumps({"asset": {"version": "2.0"}, "nodes": [{"name": "a"}]}))
    out = tmp_path / "groom.usda"
    result = run_cli("import", src, "-o", out)
    assert result.code == 2 and len(result.err.strip().splitlines()) == 1
    assert "without spring bones" in result.err and not out.exists()


def test_unknown_and_missing_files(tmp_path):
    junk = tmp_path / "notes.txt"
    junk.write_bytes(b"\x01\x02\x03 hello")
    for src, words in ((junk, "unknown file format"), (tmp_path / "missing.hair", "no such file")):
        result = run_cli("import", src, "-o", tmp_path / "groom.usda")
        assert result.code == 2 and words in result.err and len(result.err.strip().splitlines()) == 1
    assert not (tmp_path / "groom.usda").exists()


def test_missing_output_folders_are_created(tmp_path):
    points, counts = synthetic_strands(5, 6)
    src = write_hair(tmp_path / "a.hair", points, counts)
    result = run_cli("import", src, "-o", tmp_path / "new" / "folder" / "groom.usda")
    assert result.code == 0, result.err
    assert (tmp_path / "new" / "folder" / "groom.usda").is_file()


def test_uncreatable_output_folder_writes_nothing(tmp_path):
    points, counts = synthetic_strands(5, 6)
    src = write_hair(tmp_path / "a.hair", points, counts)
    result = run_cli("import", src, "-o", "/proc/celhair-nowhere/groom.usda")  # refused even to root
    assert result.code == 2 and "cannot create the output folder" in result.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.hair"]


def test_existing_groom_untouched_when_the_import_fails(tmp_path):
    out = tmp_path / "groom.usda"
    out.write_text("#usda 1.0\n")
    bad = tmp_path / "bad.hair"
    bad.write_bytes(b"HAIR" + bytes(20))
    assert run_cli("import", bad, "-o", out).code == 2
    assert out.read_text() == "#usda 1.0\n"


def test_seeded_wisps_give_identical_files(tmp_path):
    points, counts = synthetic_strands(600, 10, seed=9)
    src = write_hair(tmp_path / "a.hair", points, counts)
    first, second = tmp_path / "a.usda", tmp_path / "b.usda"
    for out in (first, second):
        assert run_cli("import", src, "-o", out, "--wisps", "12", "--seed", "4").code == 0
    assert first.read_text() == second.read_text()
    assert np.char.count(first.read_text(), "def BasisCurves") == 12
