"""The ``celhair`` command: one subcommand per job.

Each area registers its subcommands from a ``cli`` module of its own (see
``COMMAND_MODULES``); every subcommand has ``--help`` with its flags, defaults
and an example. Errors are one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from celhair.cli_types import HelpFormatter
from celhair.errors import CelHairError
from celhair.memory import out_of_memory_line

# Modules that define ``register(subparsers)``; areas add theirs here.
COMMAND_MODULES = (
    "celhair.examples.cli",
    "celhair.schemas.cli",
    "celhair.importers.cli",
    "celhair.tracking.cli",
    "celhair.procedurals.cli",
    "celhair.sim.cli",
    "celhair.render.cli",
    "celhair.editor.cli",
    "celhair.farm.cli",
)

EPILOG = """examples:
  celhair example side-tail -o out/side-tail
  celhair validate out/side-tail/shot.usda
  celhair info out/side-tail/shot.usda
  eval "export $(celhair env)"   # then, where installed: usdview out/side-tail/shot.usda
"""


class OneLineParser(argparse.ArgumentParser):
    """argparse with usage errors on one line (argparse prints the whole usage
    first, several lines for most subcommands); exit status 2 as before."""

    def error(self, message: str) -> None:
        text = " ".join(message.split())
        self.exit(2, f"{self.prog}: error: {text}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="celhair",
        description="Anime-style hair for USD: skeleton-based blobby wisps that split and merge.",
        epilog=EPILOG,
        formatter_class=HelpFormatter,
    )
    from celhair import __version__

    parser.add_argument("--version", action="version", version=f"celhair {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers, HelpFormatter)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (0 ok, 1 findings, 2 bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except CelHairError as exc:
        print(f"celhair {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except MemoryError:  # a size no estimate caught: still one line, outputs stay atomic
        print(f"celhair {args.command}: error: {out_of_memory_line()}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"celhair {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
