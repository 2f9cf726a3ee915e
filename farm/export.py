"""What the job exporters share: how a layer's frames become a farm's frame
range and chunk size when the farm substitutes only a chunk's first and last
frame (OpenCue's ``#FRAME_START#``/``#FRAME_END#``, OpenJD's contiguous chunks)."""

from __future__ import annotations

import dataclasses

from celhair.farm.job import Layer
from celhair.frames import format_frames


@dataclasses.dataclass(frozen=True)
class FarmRange:
    """A layer's frames as a farm sees them.

    ``spec`` is the whole range (celhair's grammar), ``step`` the stride a chunk's
    first..last range must carry (None when the frames are no single stepped
    range: such a layer runs one frame per task), ``chunk`` frames per task.
    """

    spec: str
    step: int | None
    chunk: int


def farm_range(layer: Layer) -> FarmRange:
    frames = list(layer.frames)
    if not frames:
        return FarmRange("1", 1, 1)
    step = frames[1] - frames[0] if len(frames) > 1 else 1
    regular = step > 0 and frames == list(range(frames[0], frames[-1] + 1, step))
    if not regular:
        return FarmRange(format_frames(frames), None, 1)
    return FarmRange(format_frames(frames), step, min(layer.chunk, len(frames)))


def chunk_spec(first_token: str, last_token: str, step: int | None) -> str:
    """The ``--frames`` value of one chunk: ``FIRST-LAST`` (``xSTEP`` when strided)."""
    return f"{first_token}-{last_token}" + (f"x{step}" if step and step > 1 else "")
