"""Replay one fuzz case with its traceback: ``python -m tests.fuzz.replay READER SEED``."""

from __future__ import annotations

import random
import sys
import tempfile
from pathlib import Path

import celhair  # noqa: F401  (registers the schema plugin)
from tests.fuzz.test_fuzz import READERS, Corpus


def main(argv: list[str]) -> int:
    reader, seed = argv[0], int(argv[1])
    make, read = READERS[reader]
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        path = make(Corpus(folder), random.Random(f"{reader}:{seed}"), folder)
        print(f"mutant: {path}")
        read(path)  # raises with the full traceback
    print("read or refused cleanly")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
