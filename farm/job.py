"""The farm's model of a job: layers of ``celhair`` commands over frames.

A job is what ``celhair farm`` runs on Dask and what it exports to OpenCue and
Open Job Description, so the three never disagree about the work. A layer is
one stage of work (``sim`` of one shot, ``cook`` or ``render`` of a frame
range, the ``gather`` that joins cooked chunks): one ``celhair`` command line
with ``FRAMES`` where a chunk's frame spec goes, the frames it covers, how many
frames one task takes, and the layers it waits for.
"""

from __future__ import annotations

import dataclasses
import shlex
from pathlib import Path

FRAMES = "{FRAMES}"  # placeholder for one chunk's frame spec in Layer.argv
THREADS = "{THREADS}"  # placeholder for the threads a worker gives the chunk
LABEL = "{LABEL}"  # placeholder for the chunk's label in file names (chunk_label)


@dataclasses.dataclass(frozen=True)
class Chunk:
    """One task of a layer: the frames it covers and the log its attempts append to."""

    layer: str
    frames: tuple[int, ...]
    log: Path

    @property
    def name(self) -> str:
        return f"{self.layer}.{chunk_label(self.frames)}"


@dataclasses.dataclass(frozen=True)
class Layer:
    """One stage of work: ``celhair ARGV`` split into chunks of ``chunk`` frames.

    ``per_frame_outputs`` is the output pattern of a layer that writes one file
    per frame (render), so a chunk can tell written frames from skipped ones;
    ``outputs`` are the files a layer writes as a whole (sim, gather). ``frames``
    are the frames to do; ``skipped`` those whose outputs were already written.
    ``scratch`` is a folder the layer owns (a cook's chunk layers), emptied before
    a run so nothing of an earlier run is gathered with it.
    """

    name: str
    argv: tuple[str, ...]
    frames: tuple[int, ...]
    chunk: int
    log_dir: Path
    depends_on: tuple[str, ...] = ()
    per_frame_outputs: str | None = None
    outputs: tuple[Path, ...] = ()
    skipped: tuple[int, ...] = ()
    scratch: Path | None = None

    def chunks(self) -> list[Chunk]:
        """The layer's tasks, in frame order; a layer without frames is one task,
        unless its frames were all written already."""
        if not self.frames:
            return [] if self.skipped else [Chunk(self.name, (), self.log_dir / f"{self.name}.log")]
        groups = [self.frames[i : i + self.chunk] for i in range(0, len(self.frames), self.chunk)]
        return [Chunk(self.name, g, self.log_dir / f"{self.name}.{chunk_label(g)}.log") for g in groups]

    def command(self, frames_spec: str, threads: int | str, label: str = "") -> list[str]:
        """The layer's argv with a chunk's frame spec, label and thread count filled in."""
        return [_fill(a, frames_spec, threads, label) for a in self.argv]

    def shell_command(self, frames_token: str, threads: int | str, label_token: str, program: str) -> str:
        """The command as one shell line for a farm manager, quoted word by word, with
        the farm's own tokens (``#FRAME_START#``, ``{{Task.Param.Frame}}``) left as
        they are so the farm can substitute them."""
        # Control characters hold the tokens' places through quoting (no path has them).
        words = [program, *(_fill(a, "\1", threads, "\2") for a in self.argv)]
        line = " ".join(shlex.quote(w) for w in words)
        return line.replace("\1", frames_token).replace("\2", label_token)


def _fill(word: str, frames_spec: str, threads: int | str, label: str) -> str:
    return word.replace(FRAMES, frames_spec).replace(THREADS, str(threads)).replace(LABEL, label)


def chunk_label(frames: tuple[int, ...]) -> str:
    """A file-name-safe label for a chunk: its first and last frame, ``0001-0004``
    (unique within a layer, whose chunks are consecutive runs of its frames)."""
    if not frames:
        return "all"
    return f"{frames[0]:04d}-{frames[-1]:04d}"


@dataclasses.dataclass(frozen=True)
class Job:
    """Layers in dependency order (a layer comes after every layer it waits for)."""

    name: str
    layers: tuple[Layer, ...]

    def layer(self, name: str) -> Layer:
        return next(layer for layer in self.layers if layer.name == name)

    @property
    def frame_count(self) -> int:
        """Frames the progress bar counts: every frame of every frame-split layer,
        one per whole-shot task."""
        return sum(len(layer.frames) or (0 if layer.skipped else 1) for layer in self.layers)
