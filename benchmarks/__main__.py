"""Run the benchmarks: ``python -m benchmarks [NAME...]`` (default: all)."""

from __future__ import annotations

import importlib
import json
import pkgutil
import sys
from pathlib import Path

import celhair  # noqa: F401  (registers the schema plugin)

RESULTS = Path(__file__).resolve().parent / "results"


def main(argv: list[str]) -> int:
    names = argv or sorted(
        m.name.removeprefix("bench_")
        for m in pkgutil.iter_modules([str(Path(__file__).parent)])
        if m.name.startswith("bench_")
    )
    RESULTS.mkdir(exist_ok=True)
    for name in names:
        print(f"== {name}", flush=True)
        result = importlib.import_module(f"benchmarks.bench_{name}").run()
        (RESULTS / f"{name}.json").write_text(json.dumps(result, indent=2) + "\n")
        print(json.dumps(result, indent=2), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
