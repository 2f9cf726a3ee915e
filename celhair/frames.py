"""Frame ranges and output patterns, one grammar for every subcommand and the farm.

Frame specs are the VFX industry's, parsed by `fileseq <https://github.com/justinfx/fileseq>`_
so they read as they do in other pipeline tools:

========== ============================
``7``      one frame
``1-49``   1 to 49 inclusive
``1-49x2`` every second frame: 1, 3, ..., 49
``1,5,10-20`` a list of frames and ranges
``-5-5``   negative frames are frames too
========== ============================

A range that ends before it starts (``10-1``) is refused as the typo it usually is.

Output patterns mark where the frame number goes, zero-padded:

============ ==========================================================
``####``     one digit per ``#`` (``beauty.####.exr`` -> ``beauty.0021.exr``)
``@``        one digit per ``@``
``%04d``     printf style (``%d``: no padding)
``$F4``      Houdini style (``$F``: no padding)
============ ==========================================================

Frames are whole numbers, each named once (``1,1`` is frame 1); a spec that names sub-frames or more than
:data:`MAX_FRAMES` frames is bad input.
"""

from __future__ import annotations

import re
from pathlib import Path

import fileseq

from celhair.errors import CelHairError

MAX_FRAMES = 100_000
"""The most frames one spec may name (a shot of over an hour at 24 fps)."""

FRAMES_HELP = "frames: 7, 1-49, 1-49x2 (every 2nd) or 1,5,10-20"
"""The ``--frames`` help text every subcommand shares (each adds its own default)."""
PATTERN_HELP = "#### (one digit per #), @, %%04d or $F4 becomes the zero-padded frame number"
"""The help text for output paths that name one file per frame (argparse help: ``%%`` shows ``%``)."""

_PATTERN = re.compile(r"#+|@+|%0?(\d*)d|\$F(\d*)")
_RANGE = re.compile(r"(-?\d+)-(-?\d+)")
_EXAMPLES = "e.g. --frames 1-49, 1-49x2 or 1,5,10-20"


def parse_frames(spec: str) -> list[int]:
    """The frames ``spec`` names, in its order (see the module doc for the grammar)."""
    text = str(spec).strip()
    if not text:
        raise CelHairError("--frames is empty", fix=f"name frames, {_EXAMPLES}")
    try:
        frame_set = fileseq.FrameSet(text)
    except fileseq.MaxSizeException:
        raise CelHairError(
            f"--frames {text!r} names more than {MAX_FRAMES:,} frames",
            fix="split the shot into shorter ranges",
        ) from None
    except fileseq.ParseException:
        raise CelHairError(f"--frames {text!r} is not a frame spec", fix=_EXAMPLES) from None
    if len(frame_set) > MAX_FRAMES:
        raise CelHairError(
            f"--frames {text!r} names {len(frame_set):,} frames, more than {MAX_FRAMES:,}",
            fix="split the shot into shorter ranges",
        )
    for part in text.split(","):
        bounds = _RANGE.match(part.strip())
        if bounds and int(bounds.group(2)) < int(bounds.group(1)):
            raise CelHairError(
                f"--frames {text!r}: the range {part.strip()} ends before it starts",
                fix="give A-B with A <= B",
            )
    frames = list(frame_set)
    if any(float(f) != int(f) for f in frames):
        raise CelHairError(f"--frames {text!r} names sub-frames", fix="name whole frames, " + _EXAMPLES)
    return [int(f) for f in frames]


def format_frames(frames: list[int]) -> str:
    """The shortest spec naming ``frames`` (sorted), e.g. ``[1, 3, 5, 9]`` -> ``'1-5x2,9'``."""
    if not frames:
        raise ValueError("no frames to format")
    return str(fileseq.FrameSet.from_iterable(sorted(int(f) for f in frames), sort=True))


def stage_frames(spec: str | None, stage) -> list[int] | None:
    """``spec``'s frames, else the stage's authored start..end (whole frames covering it),
    else None: the caller decides what a stage without a time range means."""
    if spec is not None:
        return parse_frames(spec)
    if not stage.HasAuthoredTimeCodeRange():
        return None
    import math

    start, end = math.floor(stage.GetStartTimeCode()), math.ceil(stage.GetEndTimeCode())
    if end - start + 1 > MAX_FRAMES:
        raise CelHairError(
            f"the stage's time range {start}-{end} holds more than {MAX_FRAMES:,} frames",
            fix="pass --frames with the frames to process",
        )
    return list(range(start, end + 1))


def contiguous(frames: list[int], what: str) -> tuple[int, int]:
    """(first, last) of frames that run one by one upwards, for work that is sequential in
    time (simulation); anything else is bad input."""
    first, last = frames[0], frames[-1]
    if frames != list(range(first, last + 1)):
        raise CelHairError(
            f"{what} runs through time frame by frame, but --frames {format_frames(frames)} skips or "
            "reorders frames",
            fix="pass a plain range, e.g. --frames 1-49",
        )
    return first, last


def has_frame_token(pattern: str) -> bool:
    """Whether an output path has a place for the frame number."""
    return _PATTERN.search(str(pattern)) is not None


def frame_path(pattern: str, frame: int | float, count: int = 1) -> Path:
    """``pattern`` with its (first) frame token replaced by the zero-padded ``frame``.

    A pattern without a token is allowed for a single frame; for more it is bad input, since
    every frame would overwrite the last.
    """
    pattern = str(pattern)
    match = _PATTERN.search(pattern)
    if match is None:
        if count > 1:
            raise CelHairError(
                f"-o {pattern} has no #### for the frame number but {count} frames are written",
                fix="put a frame token in the file name, e.g. -o out/beauty.####.exr",
            )
        return Path(pattern)
    token = match.group(0)
    if token[0] in "#@":
        width = len(token)
    else:
        digits = match.group(1) if token[0] == "%" else match.group(2)
        width = int(digits) if digits else 0
    number = f"{int(frame):0{width}d}" if width else f"{int(frame)}"
    return Path(pattern[: match.start()] + number + pattern[match.end() :])
