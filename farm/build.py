"""Turning ``celhair farm`` arguments into a Job, checking everything that can be
checked on the client first (frames, stages, output folders, the camera), so bad
input is one line and exit status 2 before any task is submitted.

Paths in the chunks' commands are absolute: a worker may run in another folder.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from celhair.errors import CelHairError
from celhair.farm.job import FRAMES, LABEL, THREADS, Job, Layer
from celhair.fileio import open_stage, prepare_output_folder
from celhair.frames import contiguous, frame_path, stage_frames

QUIET = "--quiet"  # every local command takes it: no progress bar in the chunk logs


def build_job(command: str, args: argparse.Namespace, actions: list[argparse.Action]) -> Job:
    """The job ``celhair farm COMMAND`` runs or exports."""
    if command == "sim":
        return _sim_job(args, actions)
    return _frames_job(command, args, actions)


def _job_name(command: str, path: Path, given: str | None) -> str:
    name = given or f"{command}-{path.name.split('.')[0]}"
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def _logs(args: argparse.Namespace, beside: Path) -> Path:
    folder = Path(args.logs) if args.logs else beside.parent / "farm-logs"
    prepare_output_folder(folder / "x.log")
    return folder.resolve()


def _sim_layer(name: str, shot: Path, frames: list[int], out: Path, logs: Path, extra: list[str]) -> Layer:
    from celhair.sim.sim_layer import shot_path_for

    first, last = contiguous(frames, f"the simulation of {shot}")
    if out.suffix != ".usdc":
        raise CelHairError("the sim layer must be a .usdc file", file=out, fix="name the output OUT.usdc")
    prepare_output_folder(out)
    argv = ("sim", str(shot), *extra, "--frames", FRAMES, "-o", str(out), "--threads", THREADS, QUIET)
    return Layer(
        name,
        argv,
        tuple(range(first, last + 1)),
        last - first + 1,
        logs,
        outputs=(out, shot_path_for(out)),
    )


def _sim_job(args: argparse.Namespace, actions: list[argparse.Action]) -> Job:
    from celhair.farm.cli import forward

    extra = forward(actions, args)
    layers: list[Layer] = []
    outputs: dict[Path, Path] = {}
    for shot_text in args.shots:
        shot = Path(shot_text).resolve()
        stage = open_stage(shot_text)
        frames = stage_frames(args.frames, stage)
        if frames is None:
            raise CelHairError(
                "the shot has no time range to simulate",
                file=shot_text,
                fix="pass --frames, e.g. --frames 1-49",
            )
        try:
            out = Path(args.output.format(dir=shot.parent, stem=shot.name.split(".")[0])).resolve()
        except (KeyError, IndexError, ValueError):
            raise CelHairError(
                f"-o {args.output} has a placeholder other than {{dir}} and {{stem}}",
                fix="e.g. -o '{dir}/{stem}.sim.usdc'",
            ) from None
        if out in outputs:
            raise CelHairError(
                f"-o {args.output} gives the same sim layer {out} for {outputs[out]} and {shot}",
                fix="put {stem} or {dir} in -o",
            )
        outputs[out] = shot
        name = "sim" if len(args.shots) == 1 else f"sim-{len(layers) + 1}-{shot.name.split('.')[0]}"
        logs = _logs(args, out)
        layers.append(_sim_layer(name, shot, frames, out, logs, extra))
    return Job(_job_name("sim", Path(args.shots[0]).resolve(), args.name), tuple(layers))


def _frames_job(command: str, args: argparse.Namespace, actions: list[argparse.Action]) -> Job:
    """render or cook, split by frame, after a sim of the stage when --sim is given."""
    from celhair.farm.cli import forward

    given = Path(args.stage)
    stage = open_stage(given)
    frames = stage_frames(args.frames, stage)
    if frames is None:
        if command == "cook":
            raise CelHairError(
                "the stage has no time range to split into chunks",
                file=given,
                fix="pass --frames, or cook it locally with celhair cook",
            )
        frames = [1]
    layers: list[Layer] = []
    work_stage = given.resolve()
    output = Path(args.output).resolve()
    logs = _logs(args, output)
    if args.sim:
        from celhair.sim.sim_layer import shot_path_for

        sim_out = Path(args.sim).resolve()
        shot_frames = stage_frames(None, stage) or frames
        # From the shot's first frame (the rest state) to the last frame asked for.
        span = list(range(min(shot_frames[0], min(frames)), max(frames) + 1))
        layers.append(_sim_layer("sim", work_stage, span, sim_out, logs, []))
        work_stage = shot_path_for(sim_out)
    depends = ("sim",) if args.sim else ()
    args.stage = str(work_stage)
    if command == "render":
        layers.append(_render_layer(args, actions, stage, frames, output, logs, depends, forward))
    else:
        layers += _cook_layers(args, actions, frames, output, logs, depends, forward)
    return Job(_job_name(command, given.resolve(), args.name), tuple(layers))


def _render_layer(args, actions, stage, frames, output: Path, logs: Path, depends, forward) -> Layer:
    from celhair.render.cli import _resolution
    from celhair.render.scene import read_scene

    if output.suffix.lower() != ".exr":
        raise CelHairError(f"-o {args.output} is not an .exr path", fix="pass e.g. -o out/beauty.####.exr")
    pattern = str(output)
    targets = {f: frame_path(pattern, f, len(frames)) for f in frames}
    for target in {t.parent: t for t in targets.values()}.values():
        prepare_output_folder(target)
    if not args.sim:  # the camera and resolution at the first frame, as celhair render checks them
        res = getattr(args, "res", None)
        read_scene(
            stage,
            frames[0],
            file=args.stage,
            camera_path=getattr(args, "camera", None),
            resolution=_resolution(res) if res else None,
        )

    def written(frame: int) -> bool:
        target = targets[frame]
        return target.exists() and (not args.png or target.with_suffix(".png").exists())

    skipped = () if args.overwrite else tuple(f for f in frames if written(f))
    args.output = pattern
    argv = ("render", *forward(actions, args), "--frames", FRAMES, "--threads", THREADS, QUIET)
    return Layer(
        "render",
        argv,
        tuple(f for f in frames if f not in skipped),
        args.chunk,
        logs,
        depends_on=depends,
        per_frame_outputs=pattern,
        skipped=skipped,
    )


def _cook_layers(args, actions, frames, output: Path, logs: Path, depends, forward) -> list[Layer]:
    if output.suffix not in (".usdc", ".usda", ".usd"):
        raise CelHairError(
            "the cooked layer must be a .usdc, .usda or .usd file",
            file=args.output,
            fix="name it e.g. mesh.usdc",
        )
    prepare_output_folder(output)
    chunks = output.with_name(output.name + ".chunks")
    args.output = str(chunks / f"{output.stem}.{LABEL}{output.suffix}")
    argv = ("cook", *forward(actions, args), "--frames", FRAMES, "--threads", THREADS, QUIET)
    cook = Layer("cook", argv, tuple(frames), args.chunk, logs, depends_on=depends, scratch=chunks)
    gather = Layer(
        "gather",
        ("farm", "gather", "-o", str(output), str(chunks)),
        (),
        1,
        logs,
        depends_on=("cook",),
        outputs=(output,),
    )
    return [cook, gather]
