"""Fingertip detection on the real SR305 frames of a rotating open hand."""

from __future__ import annotations

import numpy as np
import pytest

from celhair.tracking.depth_source import open_source
from celhair.tracking.fingertips import FingertipParams, detect_fingertips, focal_length
from celhair.tracking.fingertips_reference import fingertip_regions_numpy
from celhair.tracking.tip_tracker import pair_labels

HAND_LENGTH = 0.2  # metres, wrist to fingertip


def _foreground(depth: np.ndarray, reach: float = 0.12) -> np.ndarray:
    """The near object (hand and forearm): valid pixels within ``reach`` of the near end
    of the depth range (1st percentile, so flying pixels do not count) away from the
    image border -- found independently of the detector."""
    inner = np.zeros_like(depth, dtype=bool)
    inner[16:-16, 16:-16] = True
    valid = (depth > 0) & np.isfinite(depth)
    nearest = np.percentile(depth[valid & inner], 1)
    return valid & (depth <= nearest + reach)


@pytest.fixture(scope="module")
def frames(shared_data):
    return list(open_source(f"seq:{shared_data / 'hand-depth-sr305' / '20210326-230536'}"))


def test_two_tips_inside_the_hand(frames):
    for frame in frames:
        det = detect_fingertips(frame)
        assert det.both_seen, f"frame {frame.index}"
        hand = _foreground(frame.depth)
        for tip in det.tips:
            u, v = np.round(tip.pixel).astype(int)
            window = hand[v - 2 : v + 3, u - 2 : u + 3]
            assert window.any(), f"frame {frame.index}: tip at {tip.pixel} is off the hand"
            assert 0.3 < tip.position[2] < 0.7
        assert np.linalg.norm(det.tips[0].position - det.tips[1].position) > 0.01


def test_tips_move_plausibly_between_frames(frames):
    previous = None
    for frame in frames:
        tips = [t.position for t in detect_fingertips(frame).tips]
        labelled = pair_labels(previous or {1: None, 2: None}, tips)
        if previous is not None:
            for k in (1, 2):
                jump = np.linalg.norm(labelled[k] - previous[k])
                assert jump < HAND_LENGTH, f"frame {frame.index}: tip {k} jumped {jump:.3f} m"
        previous = labelled


def test_kernel_matches_reference_on_real_frames(frames):
    for frame in frames[:3]:
        det = detect_fingertips(frame)
        labels, _ = fingertip_regions_numpy(frame.depth, FingertipParams(), focal_length(frame.intrinsics))
        np.testing.assert_array_equal(det.labels, labels)
