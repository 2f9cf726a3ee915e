"""Each shared helper exists once, and the engines sit on core, schemas and the
field door only: checked over the source text, so a copy or a sideways import
added later fails here."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ENGINES = ("procedurals", "render", "sim", "tracking", "importers")
PACKAGES = ("celhair", "schemas", *ENGINES, "editor")
# What an engine may import besides itself: core modules, schemas, the field door.
CORE = (
    "celhair._core",
    "celhair.digest",
    "celhair.errors",
    "celhair.fileio",
    "celhair.frames",
    "celhair.json_values",
    "celhair.usd_specs",
    "celhair.xform",
)
ALLOWED = (*CORE, "celhair.cli_types", "celhair.schemas", "celhair.procedurals.field")


def _sources() -> dict[str, str]:
    files = sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))
    return {str(p.relative_to(ROOT)): p.read_text() for p in files}


@pytest.mark.parametrize(
    "pattern, home",
    [
        (r"\*\*\s*\(\s*1(\.0)?\s*/\s*3(\.0)?\s*\)|np\.cbrt", "celhair/xform.py"),  # det^(1/3)
        (r"os\.path\.relpath", "celhair/usd_specs.py"),  # sublayer paths
        (r"def define_prim_spec\b", "celhair/usd_specs.py"),
        (r"Sdf\.AttributeSpec\(prim_spec|def _attr\b", "celhair/usd_specs.py"),
        (r"Vt\.(Vec3f|Float)Array\.FromNumpy\(np\.ascontiguousarray", "celhair/usd_specs.py"),
        (r"layer\.timeCodesPerSecond\s*=", "celhair/usd_specs.py|celhair/examples/stage.py"),
        (r"class \w*Formatter\b|ArgumentDefaultsHelpFormatter", "celhair/cli_types.py"),
        (r"argparse\.ArgumentTypeError\(\"must be greater|def _positive\b", "nowhere"),
    ],
)
def test_each_helper_lives_in_one_place(pattern, home):
    found = sorted({path for path, text in _sources().items() if re.search(pattern, text)})
    homes = home.split("|")
    assert all(path in homes for path in found), found
    if home != "nowhere":
        assert found, f"{pattern} is not in {home} any more: update this test"


def _imports(text: str) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
    return {n for n in names if n.startswith("celhair.")}


@pytest.mark.parametrize("engine", ENGINES)
def test_engines_import_only_core_schemas_and_the_field_door(engine):
    own = f"celhair.{engine}"
    for path, text in _sources().items():
        if not path.startswith(f"{engine}/"):
            continue
        for name in _imports(text):
            if name == own or name.startswith(own + "."):
                continue
            assert any(name == a or name.startswith(a + ".") for a in ALLOWED), f"{path} imports {name}"
