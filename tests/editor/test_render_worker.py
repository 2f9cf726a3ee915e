"""The viewport's render worker keeps built parts by content: an edit rebuilds only
the hair field it touches, and the frame it renders then equals a from-scratch
render of the same stage exactly."""

from __future__ import annotations

import contextlib
import itertools
import queue

import numpy as np
import pytest

from celhair.editor import Session
from celhair.editor.render_worker import RenderJob, RenderWorker
from celhair.examples import write_example
from celhair.render.renderer import RenderOptions, render_frame
from celhair.render.scene import read_scene

WAIT_S = 120
SIZE = (160, 90)


@pytest.fixture
def character(tmp_path):
    write_example("character", tmp_path)
    session = Session(tmp_path / "shot.usda")
    yield session
    session.close()


@contextlib.contextmanager
def _rendering():
    """A render worker, and a function that renders one scene through it (refined) and
    returns its result; the worker stops on leaving."""
    done: queue.Queue = queue.Queue()
    worker = RenderWorker(done.put, lambda job, exc: done.put(exc))
    generations = itertools.count(1)

    def render(scene):
        worker.submit(RenderJob(next(generations), "refined", scene, RenderOptions()))
        result = done.get(timeout=WAIT_S)
        assert not isinstance(result, Exception), result
        return result

    try:
        yield worker, render
    finally:
        worker.stop()


def _scene(session: Session):
    return read_scene(session.stage, 1.0, file=str(session.path), resolution=SIZE)


def test_an_edit_rebuilds_only_its_field_and_equals_a_fresh_render(character):
    prims = character.skeleton_paths()
    assert len(prims) >= 2
    # Two fields: one prim at its own threshold no longer blends with the rest.
    character.set_threshold(0.45, [prims[0]])
    with _rendering() as (worker, render):
        first = render(_scene(character))
        assert len(first.job.scene.hair) == 2
        assert sorted(worker.built_parts) == ["hair", "hair", "surfaces"]

        character.select(prims[-1])  # a prim of the other field
        character.move([0.0, 0.0, 0.03])
        scene = _scene(character)
        result = render(scene)
        assert worker.built_parts == ["hair"]  # the edited field alone; meshes and the other field kept

        fresh = render_frame(_scene(character), RenderOptions())
        assert not np.array_equal(result.frame.beauty, first.frame.beauty)  # the edit shows
        for name in ("beauty", "depth", "ids", "normal", "outline"):
            assert np.array_equal(getattr(result.frame, name), getattr(fresh, name)), name

        render(scene)  # same content, new camera-free job: nothing built
        assert worker.built_parts == []


def test_a_node_drag_rebuilds_only_its_curves_and_equals_a_fresh_render(character):
    prim = character.skeleton_paths()[0]
    with _rendering() as (worker, render):
        first = render(_scene(character))
        assert worker.rebuilt_curves == []  # nothing to start from: built whole
        character.select(prim, curve=1, node=3)
        character.move([0.0, 0.01, 0.02])
        character.set_radius(0.03)
        result = render(_scene(character))
        assert worker.rebuilt_curves == [1]  # one field, one curve rebuilt in it
        render(_scene(character))  # the same content again: nothing rebuilt
        assert worker.rebuilt_curves == [1]
        fresh = render_frame(_scene(character), RenderOptions())
        assert not np.array_equal(result.frame.beauty, first.frame.beauty)  # the edit shows
        for name in ("beauty", "depth", "ids", "normal", "outline"):
            assert np.array_equal(getattr(result.frame, name), getattr(fresh, name)), name
