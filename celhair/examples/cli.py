"""``celhair example``: write the bundled example stages."""

from __future__ import annotations

import argparse

from celhair.examples import EXAMPLES, write_example


def _run(args: argparse.Namespace) -> int:
    names = list(EXAMPLES) if args.name == "all" else [args.name]
    for name in names:
        out = args.output if len(names) == 1 else f"{args.output}/{name}"
        for path in write_example(name, out):
            print(f"wrote {path}")
    return 0


def register(subparsers, formatter) -> None:
    parser = subparsers.add_parser(
        "example",
        help="write an example groom and shot",
        description="Write an example groom.usda and shot.usda modelled on the paper's results:\n"
        "  side-tail    48 skeletons gathered into one side tail (figs. 14-15)\n"
        "  split-merge  one wisp of 7 skeletons, variant set tips = gathered | spread (figs. 12-13)\n"
        "  character    an anime head: 210 skeletons in bangs, side locks, back hair, twin tails, ahoge\n"
        "  all          every example, each into a folder of its own under -o",
        epilog="example:\n  celhair example character -o out/character\n  celhair example all -o out",
        formatter_class=formatter,
    )
    parser.add_argument("name", choices=[*EXAMPLES, "all"], help="which example")
    parser.add_argument("-o", "--output", default="out", help="folder to write into")
    parser.set_defaults(run=_run)
