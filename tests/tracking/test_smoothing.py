"""Labels across frames by the nearer pairing, and smoothing that drops spikes."""

from __future__ import annotations

import numpy as np
import pytest

from celhair.tracking.tip_tracker import SmoothingParams, TipTracker, pair_labels, robust_mean


def test_pairing_keeps_labels_when_detection_order_swaps():
    prev = {1: np.array([0.0, 0, 0.6]), 2: np.array([0.05, 0, 0.6])}
    a, b = np.array([0.051, 0.001, 0.6]), np.array([0.001, 0.0, 0.6])
    out = pair_labels(prev, [a, b])
    assert out[1] is b and out[2] is a
    single = pair_labels(prev, [np.array([0.049, 0, 0.6])])
    assert list(single) == [2]


def _path(frames: int) -> np.ndarray:
    t = np.arange(frames)[:, None] / 30.0
    return np.hstack([0.1 * t, 0.02 * np.sin(3 * t), 0.6 + 0.0 * t])


@pytest.mark.parametrize(
    ("params", "dense"),
    [(SmoothingParams(), True), (SmoothingParams(), False), (SmoothingParams.paper(window=7), False)],
    ids=["mad-dense", "mad-sparse", "paper-sparse"],
)
def test_injected_spikes_are_removed(params, dense):
    """Sparse: at most one spike per window (what the paper's mean-then-drop rule handles);
    dense: random frames, so two spikes may share a window (the default median rule)."""
    rng = np.random.default_rng(7)
    frames = 90
    truth = {1: _path(frames), 2: _path(frames) + np.array([0.03, 0, 0])}
    if dense:
        spikes = set(rng.choice(np.arange(10, frames), size=12, replace=False).tolist())
    else:
        spikes = set(range(10, frames, params.window + 1))
    tracker = TipTracker(params)
    plain = TipTracker(SmoothingParams(window=params.window, k=1e9))  # average only
    errors, plain_errors = [], []
    spiked = {1: set(), 2: set()}
    for i in range(frames):
        tips = [truth[1][i], truth[2][i]]
        if i in spikes:
            # a 10-12 cm jump, away from the other tip (so the pairing still holds)
            away = -1.0 if i % 2 == 0 else 1.0
            tips[i % 2] = tips[i % 2] + np.array([away * 0.1, *rng.uniform(-0.05, 0.05, 2)])
            spiked[i % 2 + 1].add(i)
        if rng.random() < 0.5 and i > 0:
            tips = tips[::-1]  # detection order is arbitrary (labels are set by frame 0)
        out = tracker.update(tips)
        ref = plain.update(tips)
        if i >= params.window:
            # the mean of the window's good samples: what dropping the spikes leaves
            good = {k: [j for j in range(i - params.window + 1, i + 1) if j not in spiked[k]] for k in (1, 2)}
            expected = {k: truth[k][good[k]].mean(axis=0) for k in (1, 2)}
            for k in (1, 2):
                errors.append(np.linalg.norm(out[k] - expected[k]))
                plain_errors.append(np.linalg.norm(ref[k] - expected[k]))
    assert max(errors) < 0.0005  # spikes leave no trace
    assert max(plain_errors) > 0.015  # while a plain average is dragged by them


def test_robust_mean_of_clean_samples_is_their_mean():
    rng = np.random.default_rng(0)
    s = rng.normal(0, 0.001, (6, 3))
    np.testing.assert_allclose(robust_mean(s), s.mean(axis=0))


def test_labels_expire_after_the_window():
    tracker = TipTracker(SmoothingParams(window=3))
    tracker.update([np.zeros(3), np.ones(3)])
    for _ in range(3):
        out = tracker.update([])
    assert out[1] is None and out[2] is None
