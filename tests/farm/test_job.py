"""The job model: chunks over the frame grammar, commands as farms see them."""

from __future__ import annotations

import shlex
from pathlib import Path

from celhair.farm.export import FarmRange, chunk_spec, farm_range
from celhair.farm.job import FRAMES, LABEL, THREADS, Layer, chunk_label
from celhair.farm.tasks import frame_errors
from celhair.frames import format_frames, parse_frames


def _layer(spec: str, chunk: int, argv=("render", "a b.usda", "--frames", FRAMES, "--threads", THREADS)):
    return Layer("render", tuple(argv), tuple(parse_frames(spec)), chunk, Path("/logs"))


def test_chunks_are_consecutive_runs_of_the_frames_in_order_and_cover_each_once():
    for spec, chunk in (("1-49", 4), ("1-49x2", 5), ("1,5,10-20", 3), ("-5-5", 4), ("7", 4)):
        layer = _layer(spec, chunk)
        chunks = layer.chunks()
        assert [f for c in chunks for f in c.frames] == parse_frames(spec)
        assert all(1 <= len(c.frames) <= chunk for c in chunks)
        assert len({c.log for c in chunks}) == len(chunks)  # one log per chunk
    specs = [format_frames(list(c.frames)) for c in _layer("1-15x2", 3).chunks()]
    assert [parse_frames(s) for s in specs] == [[1, 3, 5], [7, 9, 11], [13, 15]]
    assert chunk_label((1, 3, 5)) == "0001-0005" and chunk_label((-3, 0)) == "-003-0000"


def test_a_layer_whose_frames_are_all_written_has_no_chunks():
    done = Layer("render", ("render",), (), 4, Path("/logs"), skipped=(1, 2))
    assert done.chunks() == []
    whole = Layer("gather", ("farm", "gather"), (), 1, Path("/logs"))
    assert [c.name for c in whole.chunks()] == ["gather.all"]


def test_farm_ranges_stride_only_single_stepped_ranges():
    assert farm_range(_layer("1-48", 4)) == FarmRange("1-48", 1, 4)
    assert farm_range(_layer("1-47x2", 5)) == FarmRange("1-47x2", 2, 5)
    assert farm_range(_layer("1,5,10-20", 4)).step is None  # irregular: one frame per task
    assert farm_range(_layer("1,5,10-20", 4)).chunk == 1
    assert chunk_spec("#FRAME_START#", "#FRAME_END#", 2) == "#FRAME_START#-#FRAME_END#x2"


def test_shell_commands_quote_paths_and_keep_the_farms_tokens():
    argv = ("cook", "my shot.usda", "-o", f"c/m.{LABEL}.usdc", "--frames", FRAMES, "-t", THREADS)
    layer = _layer("1-8", 4, argv)
    line = layer.shell_command("#FRAME_START#-#FRAME_END#", 0, "#FRAME_START#-#FRAME_END#", "celhair")
    words = shlex.split(line)
    assert words == [
        "celhair", "cook", "my shot.usda", "-o", "c/m.#FRAME_START#-#FRAME_END#.usdc",
        "--frames", "#FRAME_START#-#FRAME_END#", "-t", "0",
    ]  # fmt: skip
    assert layer.command("1-4", 2, "0001-0004")[3] == "c/m.0001-0004.usdc"


def test_frame_errors_read_the_local_commands_lines():
    lines = [
        "celhair render: frame 2 failed: shot.usda: /Hair: point 5 is not finite; fix it",
        "celhair render: 1 frame(s) failed: 2",
    ]
    assert frame_errors(lines, 1) == ({2: "shot.usda: /Hair: point 5 is not finite; fix it"}, "")
    assert frame_errors(["celhair sim: error: shot.usda: bad"], 2) == ({}, "shot.usda: bad")
    assert frame_errors(["rendering..."], -9) == ({}, "killed by signal 9: rendering...")
