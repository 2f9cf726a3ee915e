"""Fingertip drawing in the editor: a recorded session authors the same strokes as
``celhair track``; Kinect as far as it can be tested without one."""

from __future__ import annotations

import ctypes.util
import shutil

import numpy as np
import pytest

from celhair.editor import Session
from celhair.editor.fingertip_drawing import FingertipDrawing
from celhair.errors import CelHairError
from celhair.fileio import open_stage
from celhair.schemas.skeleton import read_skeletons
from tests.conftest import run_cli

TAIL = "/Character/Head/Hair/SideTail"


def _world_curves(sk):
    world = sk.world_points()
    scale = abs(np.linalg.det(sk.local_to_world[:3, :3])) ** (1 / 3)
    return [(world[sk.curve(c)], sk.radius[sk.curve(c)] * scale) for c in range(sk.curve_count)]


def test_replayed_session_authors_the_same_strokes_as_celhair_track(example_copy, pedal_session):
    tracked_folder = example_copy("side-tail")
    edit_folder = shutil.copytree(tracked_folder, tracked_folder.parent / "edited")
    result = run_cli(
        "track", "--no-preview", "--source", f"session:{pedal_session}",
        "--stage", tracked_folder / "shot.usda", "--layer", tracked_folder / "tracked.usda",
    )  # fmt: skip
    assert result.code == 0, result.err
    tracked = [
        sk for sk in read_skeletons(open_stage(tracked_folder / "shot.usda")) if "/Tracked/" in sk.path
    ]
    assert len(tracked) == 2

    with Session(edit_folder / "shot.usda") as session:
        before = session.skeletons(TAIL).curve_count
        drawing = FingertipDrawing(session, f"session:{pedal_session}")
        refs = drawing.run()
        drawing.close()
        assert [r[1] for r in refs] == [before, before + 1]
        assert session.undo_labels == ["new skeleton", "new skeleton"]  # one undoable step a stroke
        drawn = _world_curves(session.skeletons(TAIL))[before:]
        session.save()
    for sk, (points, radius) in zip(tracked, drawn, strict=True):
        ((expected_points, expected_radius),) = _world_curves(sk)
        np.testing.assert_allclose(points, expected_points, atol=2e-6)
        np.testing.assert_allclose(radius, expected_radius, rtol=1e-5)


def test_kinect_without_a_device_is_one_clear_error(example_copy):
    with Session(example_copy("side-tail") / "shot.usda") as session:
        with pytest.raises(CelHairError) as caught:
            FingertipDrawing(session, "kinect")
    message = str(caught.value)
    assert "\n" not in message
    if ctypes.util.find_library("freenect_sync") is None:
        assert "libfreenect_sync is not installed" in message and "libfreenect0.5" in message
    else:
        assert "no Kinect found" in message


def test_kinect_on_the_track_command_line_is_one_line_and_exit_2(tmp_path):
    result = run_cli("track", "--no-preview", "--source", "kinect", "--layer", tmp_path / "t.usda")
    assert result.code == 2 and len(result.err.strip().splitlines()) == 1
    assert "Kinect" in result.err or "libfreenect" in result.err
    result = run_cli("track", "--no-preview", "--source", "kinect:x", "--layer", tmp_path / "t.usda")
    assert result.code == 2 and "device index" in result.err
    assert not (tmp_path / "t.usda").exists()
