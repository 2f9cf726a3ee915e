"""Regenerate ``generatedSchema.usda`` and ``plugInfo.json`` from ``schema.usda``.

Uses usd-core's own generator (``python -m pxr.Usd.usdGenSchema``, which needs
jinja2) and then fills in the ``@PLUG_INFO_*@`` placeholders it leaves for a
codeless, resource-only plugin whose files sit beside ``plugInfo.json``.

    python -m celhair.schemas.generate          # rewrite the generated files
    python -m celhair.schemas.generate --check  # exit 1 if they are stale
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from celhair.cli_types import HelpFormatter

SCHEMA_DIR = Path(__file__).resolve().parent
GENERATED = ("generatedSchema.usda", "plugInfo.json")


def _fill_plug_info(text: str) -> str:
    """Resolve the placeholders for a resource plugin rooted at its own folder."""
    info = json.loads("\n".join(line for line in text.splitlines() if not line.startswith("#")))
    for plugin in info["Plugins"]:
        plugin.pop("LibraryPath", None)
        plugin["ResourcePath"] = "."
        plugin["Root"] = "."
        plugin["Type"] = "resource"
    header = "".join(line + "\n" for line in text.splitlines() if line.startswith("#"))
    return header + json.dumps(info, indent=4, sort_keys=True) + "\n"


def generate(out_dir: Path) -> dict[str, str]:
    """Run usdGenSchema on schema.usda into out_dir; return the generated texts."""
    subprocess.run(
        [sys.executable, "-m", "pxr.Usd.usdGenSchema", "-q", str(SCHEMA_DIR / "schema.usda"), str(out_dir)],
        check=True,
        capture_output=True,  # it warns about C++ build files a codeless schema does not have
    )
    texts = {name: (out_dir / name).read_text() for name in GENERATED}
    texts["plugInfo.json"] = _fill_plug_info(texts["plugInfo.json"])
    return texts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    parser.add_argument("--check", action="store_true", help="compare instead of writing; exit 1 when stale")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        texts = generate(Path(tmp))
    stale = (
        [name for name, text in texts.items() if (SCHEMA_DIR / name).read_text() != text]
        if args.check
        else []
    )
    if args.check:
        for name in stale:
            print(f"{SCHEMA_DIR / name}: stale; run `python -m celhair.schemas.generate`", file=sys.stderr)
        return 1 if stale else 0
    for name, text in texts.items():
        (SCHEMA_DIR / name).write_text(text)
        print(f"wrote {SCHEMA_DIR / name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
