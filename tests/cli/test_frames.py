"""celhair.frames: the frame grammar and output patterns every subcommand shares."""

from __future__ import annotations

import pytest
from pxr import Usd

from celhair.errors import CelHairError
from celhair.frames import contiguous, format_frames, frame_path, has_frame_token, parse_frames, stage_frames


@pytest.mark.parametrize(
    ("spec", "frames"),
    [
        ("7", [7]),
        ("1-5", [1, 2, 3, 4, 5]),
        ("1-9x2", [1, 3, 5, 7, 9]),
        ("1,5,10-12", [1, 5, 10, 11, 12]),
        (" -2-1 ", [-2, -1, 0, 1]),
        ("1,1,2", [1, 2]),
    ],
)
def test_specs_name_their_frames(spec, frames):
    assert parse_frames(spec) == frames


@pytest.mark.parametrize(
    ("spec", "words"),
    [
        ("", "empty"),
        ("abc", "not a frame spec"),
        ("1-", "not a frame spec"),
        ("5-1", "ends before it starts"),
        ("1.5", "sub-frames"),
        ("1-200000", "more than 100,000"),
        ("1-100000000", "more than 100,000"),
    ],
)
def test_bad_specs_are_one_line_errors(spec, words):
    with pytest.raises(CelHairError) as caught:
        parse_frames(spec)
    assert words in str(caught.value)
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize("frames", [[1], [1, 2, 3], [1, 3, 5, 9], [-4, 0, 4, 8, 20, 21]])
def test_format_round_trips(frames):
    assert parse_frames(format_frames(frames)) == frames


@pytest.mark.parametrize(
    ("pattern", "frame", "path"),
    [
        ("out/b.####.exr", 21, "out/b.0021.exr"),
        ("out/b.#.exr", 21, "out/b.21.exr"),
        ("out/b.@@@.exr", 7, "out/b.007.exr"),
        ("out/b.%04d.exr", 21, "out/b.0021.exr"),
        ("out/b.%d.exr", 21, "out/b.21.exr"),
        ("out/b.$F4.exr", 21, "out/b.0021.exr"),
        ("out/b.$F.exr", 3, "out/b.3.exr"),
        ("out/b.####.exr", -3, "out/b.-003.exr"),
    ],
)
def test_output_patterns(pattern, frame, path):
    assert has_frame_token(pattern)
    assert str(frame_path(pattern, frame, count=2)) == path


def test_a_path_without_token_serves_one_frame_only():
    assert not has_frame_token("out/b.exr")
    assert str(frame_path("out/b.exr", 4, count=1)) == "out/b.exr"
    with pytest.raises(CelHairError, match="no #### for the frame number"):
        frame_path("out/b.exr", 4, count=2)


def test_stage_frames_defaults_to_the_authored_range():
    stage = Usd.Stage.CreateInMemory()
    assert stage_frames(None, stage) is None
    stage.SetStartTimeCode(3)
    stage.SetEndTimeCode(6.5)
    assert stage_frames(None, stage) == [3, 4, 5, 6, 7]
    assert stage_frames("1-2", stage) == [1, 2]


def test_sequential_work_needs_a_plain_range():
    assert contiguous([4, 5, 6], "a simulation") == (4, 6)
    with pytest.raises(CelHairError, match="skips or reorders"):
        contiguous([1, 3, 5], "a simulation")
