"""The renderer's packet box query (render/cpp/packet_boxes.cpp: Embree hands its
callback several rays at once, clipped eight at a time with AVX2, four with SSE2, or
one by one) records exactly the box intervals that clipping each ray against each
span box and capsule one by one gives, bit for bit, at every width, and its
closest-entry query finds each ray's first of them (exactly, or within the capsule
clip's padding): on seeded
random grooms, with rays from every side, rays parallel to the coordinate planes and
axes (infinite slopes in the slab test) and rays along a span's chord (the capsule's
axis, where the cylinder test degenerates)."""

from __future__ import annotations

import platform
from pathlib import Path

import numpy as np
import pytest

from celhair._core import render as core
from tests.procedurals.grooms import random_groom
from tests.render.stages import groom_layer_and_field


def random_rays(points: np.ndarray, rng, n: int):
    target = points[rng.integers(0, len(points), n)] + rng.normal(scale=0.01, size=(n, 3))
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    return target - 0.3 * direction, direction


def axis_parallel_rays(points: np.ndarray, rng, n: int):
    """Directions with one or two components exactly 0."""
    direction = rng.normal(size=(n, 3))
    zero = rng.random((n, 3)) < 0.5
    zero[np.arange(n), rng.integers(0, 3, n)] = False  # keep one component
    direction[zero] = 0.0
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    target = points[rng.integers(0, len(points), n)] + rng.normal(scale=0.005, size=(n, 3))
    return target - 0.3 * direction, direction


def chord_rays(points: np.ndarray, counts: np.ndarray, n: int):
    """Along the chord of a span: from before one node towards the next."""
    ends = np.cumsum(counts)
    starts = np.array([i for e, c in zip(ends, counts, strict=True) for i in range(e - c, e - 1)])[:n]
    direction = points[starts + 1] - points[starts]
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    return points[starts] - 0.05 * direction, direction


def assert_same_crossings(layer, origins, directions, capsules: bool) -> int:
    o = np.ascontiguousarray(origins, np.float32)
    d = np.ascontiguousarray(directions, np.float32)
    packet, boxes, first_packet, first_boxes = layer.box_crossings(o, d, 10.0, capsules)
    for got, want, name in zip(packet, boxes, ("ray", "box", "t0", "t1"), strict=True):
        assert got.shape == want.shape, f"{len(got)} crossings from the packet query, {len(want)} box by box"
        assert np.array_equal(got, want), f"{name} differs at {np.flatnonzero(got != want)[:5]}"
    if capsules:
        # The closest-entry query ends each ray at the nearest entry found so far, and
        # the capsule clip pads its interval by 1e-6 of the interval's ends: its first
        # entry can come later by at most that pad, never earlier.
        finite = np.isfinite(first_boxes)
        assert np.array_equal(finite, np.isfinite(first_packet))
        late = first_packet[finite] - first_boxes[finite]
        assert (late >= 0.0).all() and (late <= 1e-6 * (2.0 * first_boxes[finite] + 10.0 + 1.0)).all()
    else:
        assert np.array_equal(first_packet, first_boxes)
    return len(packet[0])


def cpu_has_avx2() -> bool:
    flags = [line for line in Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("flags")]
    return bool(flags) and "avx2" in flags[0].split()


@pytest.fixture(params=[8, 4, 1], ids=lambda w: f"{w}-lanes")
def clip_width(request):
    """The box queries clip `param` rays at a time for the test, the widest after it."""
    if core.set_box_clip_width(request.param) != request.param:
        core.set_box_clip_width(0)
        pytest.skip("this CPU has no AVX2: no eight-lane clip")
    yield request.param
    core.set_box_clip_width(0)


@pytest.mark.skipif(platform.machine() != "x86_64", reason="the clip's lane widths are x86-64's")
def test_box_queries_clip_as_wide_as_the_cpu_allows():
    assert core.set_box_clip_width(0) == (8 if cpu_has_avx2() else 4)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("capsules", [False, True])
def test_packet_query_equals_box_by_box(seed, capsules, clip_width):
    sk = random_groom(seed, curves=8, nodes=7)
    (points, counts, *_), layer, _ = groom_layer_and_field(sk)
    rng = np.random.default_rng(seed)
    crossed = 0
    for origins, directions in (
        random_rays(points, rng, 203),
        axis_parallel_rays(points, rng, 157),
        chord_rays(points, counts, 37),
    ):
        found = assert_same_crossings(layer, origins, directions, capsules)
        assert found > len(origins) // 4, "the rays should cross boxes"
        crossed += found
    assert crossed > 200
