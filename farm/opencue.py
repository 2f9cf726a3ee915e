"""Export a farm job as an OpenCue job spec (XML) through pyoutline
(PyPI ``opencue-pyoutline``), serialized without a Cuebot.

One pyoutline ``Shell`` layer per job layer, with its frame range and chunk
size; the command's ``--frames`` is ``#FRAME_START#-#FRAME_END#`` (RQD fills in
each chunk's first and last frame); a render or cook that follows a sim
depends on it frame by frame, the cook's gather on the whole cook layer.
pyoutline writes a session folder under ``$HOME/.opencue``.
"""

from __future__ import annotations

import getpass
import os
from pathlib import Path

from celhair.errors import CelHairError
from celhair.farm.export import chunk_spec, farm_range
from celhair.farm.job import Job
from celhair.fileio import atomic_output

PROGRAM = "celhair"
THREADS = "0"  # every core the frame's host gives the process (the pool reads affinity and cgroup)


def opencue_xml(job: Job, retries: int = 2) -> str:
    """The job as OpenCue's job spec XML."""
    try:
        from outline import Outline, cuerun
        from outline.depend import DependType
        from outline.modules.shell import Shell
    except ImportError:
        raise CelHairError("pyoutline is not installed", fix="pip install 'celhair[opencue]'") from None
    outline = Outline(job.name, shot=job.name, user=getpass.getuser())
    layers = {}
    for layer in job.layers:
        span = farm_range(layer)
        frames = chunk_spec("#FRAME_START#", "#FRAME_END#", span.step) if layer.frames else ""
        command = layer.shell_command(frames, THREADS, "#FRAME_START#-#FRAME_END#", PROGRAM)
        shell = Shell(layer.name, command=[command], range=span.spec, chunk=span.chunk)
        for name in layer.depends_on:
            kind = DependType.LayerOnLayer if not layer.frames or name == "cook" else DependType.FrameByFrame
            shell.depend_on(layers[name], kind)
        outline.add_layer(shell)
        layers[layer.name] = shell
    return cuerun.OutlineLauncher(outline, user=getpass.getuser(), maxretries=retries).serialize(
        use_pycuerun=False
    )


def write_opencue(job: Job, path: str | os.PathLike[str], retries: int = 2) -> Path:
    """Write the job's OpenCue XML to ``path`` atomically."""
    xml = opencue_xml(job, retries)
    with atomic_output(path) as temp:
        temp.write_text(xml, encoding="utf-8")
    return Path(path)
