"""What a Dask worker runs for one chunk: the layer's ``celhair`` command over the
chunk's frames (see ``chunk.run_chunk``), and what the client learns back.

A chunk whose command fails raises ``ChunkFailed`` so Dask retries it (a
re-run skips the frames already written); the exception carries which frames
failed and why, read from the attempt's log, so the client can report them.
"""

from __future__ import annotations

import contextlib
import re
from pathlib import Path

from celhair.farm.chunk import run_chunk
from celhair.farm.job import Chunk, Layer, chunk_label
from celhair.fileio import stale_temps
from celhair.frames import format_frames, frame_path

# Lines the celhair subcommands print for a failed frame and for bad input.
_FRAME_FAILED = re.compile(r"^celhair \w+: frame (-?[\d.]+) failed: (.*)$")
_ERROR = re.compile(r"^celhair [\w ]+: error: (.*)$")


class ChunkFailed(Exception):
    """A chunk's command failed; ``result`` says which frames and why."""

    def __init__(self, result: dict) -> None:
        super().__init__(f"{result['chunk']}: {result['error']}")
        self.result = result

    def __reduce__(self):
        return ChunkFailed, (self.result,)


def _worker():
    try:
        from distributed import get_worker

        return get_worker()
    except (ImportError, ValueError):
        return None


def worker_threads() -> int:
    """Threads of the Dask worker running this task (1 outside a worker)."""
    worker = _worker()
    return max(1, int(worker.state.nthreads)) if worker is not None else 1


def _read_attempt(log: Path, offset: int) -> list[str]:
    with open(log, encoding="utf-8", errors="replace") as f:
        f.seek(offset)
        return f.read().splitlines()


def frame_errors(lines: list[str], returncode: int) -> tuple[dict[int, str], str]:
    """Per-frame errors named in an attempt's output, and the attempt's overall error."""
    errors: dict[int, str] = {}
    overall = ""
    for line in lines:
        if match := _FRAME_FAILED.match(line.strip()):
            errors[int(float(match.group(1)))] = match.group(2)
        elif match := _ERROR.match(line.strip()):
            overall = match.group(1)
    if returncode != 0 and not overall and not errors:
        output = [line for line in lines if line.strip() and not line.startswith("==")]
        last = output[-1].strip() if output else ""
        killed = f"killed by signal {-returncode}" if returncode < 0 else f"exit status {returncode}"
        overall = f"{killed}{': ' + last if last else ''}"
    return errors, overall


def _remove_stale_temps(layer: Layer, chunk: Chunk) -> None:
    """Temporary frames of an earlier attempt killed mid-write (its process died
    with its worker): this attempt writes those frames, so they are garbage."""
    for frame in chunk.frames:
        target = frame_path(layer.per_frame_outputs, frame, len(layer.frames))
        for temp in stale_temps(target) + stale_temps(target.with_suffix(".png")):
            with contextlib.suppress(OSError):
                temp.unlink()


def run_layer_chunk(layer: Layer, chunk: Chunk, *dependencies: object) -> dict:
    """Run one chunk of ``layer`` (``dependencies`` are the results of the chunks it
    waits for: Dask hands them over only once they are done). Returns the chunk's
    result; raises ChunkFailed when any of its frames failed."""
    threads = worker_threads()
    spec = format_frames(list(chunk.frames)) if chunk.frames else ""
    argv = layer.command(spec, threads, chunk_label(chunk.frames))
    if layer.per_frame_outputs:
        _remove_stale_temps(layer, chunk)
    offset = chunk.log.stat().st_size if chunk.log.exists() else 0
    run = run_chunk(argv, chunk.log, label=chunk.name)
    errors, overall = frame_errors(_read_attempt(chunk.log, offset), run.returncode)
    if layer.per_frame_outputs:
        count = len(layer.frames)
        missing = [f for f in chunk.frames if not frame_path(layer.per_frame_outputs, f, count).exists()]
    else:
        missing = [] if run.returncode == 0 and all(p.exists() for p in layer.outputs) else list(chunk.frames)
    failed = {f: errors.get(f) or overall or "no output written" for f in missing}
    if run.returncode != 0 and not chunk.frames:
        failed = {0: overall}  # a whole-shot task: key 0 stands for the task
    result = {
        "layer": layer.name,
        "chunk": chunk.name,
        "frames": list(chunk.frames),
        "failed": failed,
        "error": overall or "; ".join(sorted(set(failed.values()))),
        "host": run.host,
        "worker": getattr(_worker(), "address", ""),
        "seconds": run.seconds,
        "returncode": run.returncode,
    }
    if failed or run.returncode != 0:
        raise ChunkFailed(result)
    return result
