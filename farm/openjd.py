"""Export a farm job as an Open Job Description template (jobtemplate-2023-09),
which ``openjd check`` accepts and ``openjd run`` runs (PyPI ``openjd-cli``).

One step per job layer. A frame-split layer's step has a ``Frame`` task
parameter: ``CHUNK[INT]`` with contiguous chunks of ``--chunk`` frames (the
TASK_CHUNKING extension) when its frames run one by one, else ``INT`` (one
frame per task: OpenJD writes a strided chunk as ``1-7:2``, which celhair's
frame grammar reads otherwise). Steps depend on the steps they wait for.
"""

from __future__ import annotations

import os
from pathlib import Path

from celhair.errors import CelHairError
from celhair.farm.export import farm_range
from celhair.farm.job import FRAMES, LABEL, THREADS, Job, Layer
from celhair.fileio import atomic_output
from celhair.frames import format_frames

PROGRAM = "celhair"
FRAME = "{{Task.Param.Frame}}"
OPENJD_THREADS = "0"


def _step(layer: Layer) -> dict:
    whole = len(layer.frames) <= layer.chunk  # one task (a shot's sim): its frames written out
    frames = format_frames(list(layer.frames)) if whole and layer.frames else FRAME
    args = [
        a.replace(FRAMES, frames).replace(LABEL, frames).replace(THREADS, OPENJD_THREADS) for a in layer.argv
    ]
    step: dict = {"name": layer.name}
    if layer.depends_on:
        step["dependencies"] = [{"dependsOn": name} for name in layer.depends_on]
    if layer.frames and not whole:
        span = farm_range(layer)
        frames = list(layer.frames)
        contiguous = frames == list(range(frames[0], frames[-1] + 1))
        rng = span.spec.replace("x", ":")  # OpenJD writes a stride as A-B:N
        if contiguous:
            parameter = {
                "name": "Frame",
                "type": "CHUNK[INT]",
                "range": rng,
                "chunks": {"defaultTaskCount": span.chunk, "rangeConstraint": "CONTIGUOUS"},
            }
        else:
            parameter = {"name": "Frame", "type": "INT", "range": rng}
        step["parameterSpace"] = {"taskParameterDefinitions": [parameter]}
    step["script"] = {"actions": {"onRun": {"command": PROGRAM, "args": args}}}
    return step


def openjd_template(job: Job) -> dict:
    """The job as an OpenJD job template (a plain dict), checked by openjd-model."""
    template = {
        "specificationVersion": "jobtemplate-2023-09",
        "extensions": ["TASK_CHUNKING"],
        "name": job.name,
        "steps": [_step(layer) for layer in job.layers],
    }
    try:
        from openjd.model import DecodeValidationError, decode_job_template
    except ImportError:
        raise CelHairError("openjd-model is not installed", fix="pip install 'celhair[farm]'") from None
    try:
        decode_job_template(template=template, supported_extensions=["TASK_CHUNKING"])
    except DecodeValidationError as exc:  # a bug here, not bad input: say so plainly
        raise CelHairError(f"the OpenJD template does not validate ({' '.join(str(exc).split())})") from None
    return template


def write_openjd(job: Job, path: str | os.PathLike[str]) -> Path:
    """Write the job's OpenJD template as YAML to ``path`` atomically."""
    import yaml

    text = yaml.safe_dump(openjd_template(job), sort_keys=False, width=1000)
    with atomic_output(path) as temp:
        temp.write_text(text, encoding="utf-8")
    return Path(path)
