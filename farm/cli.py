"""``celhair farm render|cook|sim``: the local commands, split into chunks and run
on Dask (a LocalCluster here, or ``--scheduler tcp://HOST:PORT``), or exported as
an OpenCue job spec (``--opencue``) or an Open Job Description template
(``--openjd``). ``celhair farm gather`` joins the layers a farm cook wrote per
chunk (farm managers run it as the cook's last step)."""

from __future__ import annotations

import argparse
import importlib

from celhair.cli_types import non_negative_int, positive_int

EPILOG = """examples:
  celhair farm render out/side-tail/sim.shot.usda -o out/render/side-tail.####.exr --frames 1-48 --res 960x540
  celhair farm render shot.usda --frames 1-240 --chunk 8 --scheduler tcp://farm-head:8786
  celhair farm render out/side-tail/shot.usda --sim out/side-tail/sim.usdc -o out/render/st.####.exr
  celhair farm cook out/side-tail/sim.shot.usda --to mesh --frames 1-49 -o out/side-tail/mesh.usdc
  celhair farm sim shots/a/shot.usda shots/b/shot.usda -o '{dir}/sim.usdc'
  celhair farm render shot.usda --frames 1-240 --opencue job.xml --openjd job.yaml   # export only
"""

# The local command whose flags each farm subcommand takes, and the flags the farm sets itself.
LOCAL_COMMANDS = {
    "render": ("celhair.render.cli", {"frames", "threads", "quiet", "help"}),
    "cook": ("celhair.procedurals.cli", {"frames", "threads", "quiet", "help"}),
    "sim": ("celhair.sim.cli", {"frames", "threads", "quiet", "help", "shot", "output"}),
}


def local_parser(name: str, formatter) -> argparse.ArgumentParser:
    """The parser of the local subcommand ``name``, built by its own module."""
    module, _ = LOCAL_COMMANDS[name]
    holder = argparse.ArgumentParser(add_help=False).add_subparsers()
    importlib.import_module(module).register(holder, formatter)
    return holder.choices[name]


def local_actions(name: str, formatter) -> list[argparse.Action]:
    """The local subcommand's flags that the farm passes on to every chunk."""
    _, farm_owned = LOCAL_COMMANDS[name]
    return [a for a in local_parser(name, formatter)._actions if a.dest not in farm_owned]


def forward(actions: list[argparse.Action], args: argparse.Namespace) -> list[str]:
    """The command-line words that give the local command the values in ``args``."""
    words: list[str] = []
    for action in actions:
        if not hasattr(args, action.dest):
            continue  # a flag whose default the local command looks up itself
        value = getattr(args, action.dest)
        if not action.option_strings:
            words.append(str(value))
        elif isinstance(action, argparse._StoreTrueAction):
            words += [action.option_strings[-1]] if value else []
        elif isinstance(action, argparse._AppendAction):
            for item in value or []:
                words += [action.option_strings[-1], str(item)]
        elif value is not None and value != action.default:
            words += [action.option_strings[-1], str(value)]
    return words


def _add_farm_flags(parser: argparse.ArgumentParser, *, chunked: bool) -> None:
    from celhair.frames import FRAMES_HELP

    farm = parser.add_argument_group("farm")
    farm.add_argument(
        "--frames",
        default=argparse.SUPPRESS,
        help=f"{FRAMES_HELP} (default: the stage's start..end time codes)",
    )
    farm.add_argument(
        "--scheduler",
        default=argparse.SUPPRESS,
        metavar="tcp://HOST:PORT",
        help="a running Dask scheduler (default: a LocalCluster of one worker per available core)",
    )
    farm.add_argument(
        "--workers",
        type=positive_int,
        default=argparse.SUPPRESS,
        help="LocalCluster workers (default: one per available core)",
    )
    if chunked:
        farm.add_argument(
            "--chunk",
            type=positive_int,
            default=4,
            help="frames per task (a celhair process start costs about 1 s)",
        )
    farm.add_argument(
        "--retries",
        type=non_negative_int,
        default=2,
        help="re-runs of a chunk that fails or whose worker dies (Dask's allowed-failures set to match)",
    )
    farm.add_argument(
        "--logs",
        default=argparse.SUPPRESS,
        metavar="DIR",
        help="per-chunk logs (default: farm-logs/ beside the output)",
    )
    farm.add_argument(
        "--opencue",
        default=argparse.SUPPRESS,
        metavar="FILE.xml",
        help="write an OpenCue job spec instead of running (default: run)",
    )
    farm.add_argument(
        "--openjd",
        default=argparse.SUPPRESS,
        metavar="FILE.yaml",
        help="write an Open Job Description template instead of running (default: run)",
    )
    farm.add_argument(
        "--name", default=argparse.SUPPRESS, help="job name (default: from the stage's file name)"
    )
    farm.add_argument("-q", "--quiet", action="store_true", help="no progress bar")


# Farm flags whose default is "not given" (their help says what that means).
OPTIONAL = ("frames", "scheduler", "workers", "logs", "opencue", "openjd", "name", "sim")


def job_from_args(args: argparse.Namespace):
    """Check the farm's flags and build the job that ``args`` ask for."""
    from celhair.farm.build import build_job

    for name in OPTIONAL:
        setattr(args, name, getattr(args, name, None))
    return build_job(args.farm_command, args, args.local_actions)


def _run(args: argparse.Namespace) -> int:
    from celhair.farm.report import print_summary

    job = job_from_args(args)
    if args.opencue or args.openjd:
        if args.opencue:
            from celhair.farm.opencue import write_opencue

            print(f"wrote {write_opencue(job, args.opencue, args.retries)}")
        if args.openjd:
            from celhair.farm.openjd import write_openjd

            print(f"wrote {write_openjd(job, args.openjd)}")
        return 0
    from celhair.farm.dask_run import connect, run_job

    with connect(args.scheduler, workers=args.workers, retries=args.retries) as client:
        outcomes = run_job(client, job, retries=args.retries, progress=not args.quiet)
    return print_summary(job, outcomes, f"celhair farm {args.farm_command}")


def _run_gather(args: argparse.Namespace) -> int:
    from celhair.farm.gather import gather_layers

    path = gather_layers(args.chunks, args.output)
    print(f"wrote {path}")
    return 0


def register(subparsers, formatter) -> None:
    farm = subparsers.add_parser(
        "farm",
        help="run render, cook or sim split into chunks on Dask, or export the job to OpenCue/OpenJD",
        description="Split the work of `celhair render`, `cook` or `sim` into chunks and run each as a\n"
        "celhair process on Dask distributed (a LocalCluster of one single-threaded worker per core, or the\n"
        "scheduler given by --scheduler), with retries, a log per chunk, a progress bar and a summary.\n"
        "Exit status: 0 all frames done, 1 some frames failed, 2 bad input.",
        epilog=EPILOG,
        formatter_class=formatter,
    )
    commands = farm.add_subparsers(dest="farm_command", metavar="render|cook|sim|gather", required=True)
    for name, what in (
        ("render", "render frames (same flags as celhair render), split by frame"),
        ("cook", "cook frames to a mesh or curves layer (same flags as celhair cook), split by frame"),
        ("sim", "simulate shots (same flags as celhair sim), one task per shot"),
    ):
        local = local_parser(name, formatter)
        parser = commands.add_parser(
            name,
            help=what,
            description=f"celhair farm {name}: {what}.\n\n{local.description}",
            epilog=EPILOG,
            formatter_class=formatter,
            conflict_handler="resolve",
        )
        actions = local_actions(name, formatter)
        for action in actions:
            parser._add_action(action)
        if name == "sim":
            parser.add_argument(
                "shots", nargs="+", metavar="SHOT", help="the shots to simulate, one task each"
            )
            parser.add_argument(
                "-o",
                "--output",
                default="{dir}/{stem}.sim.usdc",
                metavar="OUT.usdc",
                help="sim layer per shot; {dir} is the shot's folder, {stem} its file name without extension",
            )
        else:
            parser.add_argument(
                "--sim",
                default=argparse.SUPPRESS,
                metavar="OUT.usdc",
                help="simulate the stage into OUT.usdc first (a task the chunks wait for), then "
                f"{name} OUT.shot.usda (default: no simulation)",
            )
        _add_farm_flags(parser, chunked=name != "sim")
        parser.set_defaults(run=_run, local_actions=actions)

    gather = commands.add_parser(
        "gather",
        help="join the layers a farm cook wrote per chunk into one layer",
        description="Join cooked chunk layers (each the same prims over some frames) into one layer with\n"
        "every frame's time samples, written atomically; the chunk files are removed afterwards.",
        epilog="example:\n  celhair farm gather -o out/side-tail/mesh.usdc out/side-tail/mesh.usdc.chunks/",
        formatter_class=formatter,
    )
    gather.add_argument("chunks", nargs="+", help="the chunk layers (or a folder holding them)")
    gather.add_argument("-o", "--output", required=True, help="the layer to write")
    gather.set_defaults(run=_run_gather)
