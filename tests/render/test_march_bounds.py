"""The lipschitz march's local bounds hold over the segments its steps rely on: at
seeded points near the tubes of random grooms (radius and weight varying along each
skeleton) and of the side tail, along directions that approach a tube, graze it or
run between merging wisps, f sampled densely on p + s d, 0 <= s <= len, stays within
the Lipschitz bound, |f(s) - f(0)| <= L s, and under the second-order bound the step
takes, f(s) <= f(0) + (f'(0) + K) s + M s^2 / 2, K the kinks where a closest point
reaches a skeleton's end (marcher.cpp, local_lipschitz). Bounds an
eighth of M's size fail somewhere, so the check can fail."""

from __future__ import annotations

import numpy as np
import pytest

from celhair._core import procedurals as pcore
from celhair.fileio import open_stage
from celhair.render.renderer import build_layers
from celhair.render.scene import read_scene
from celhair.schemas.skeleton import Skeletons
from tests.procedurals.grooms import random_groom
from tests.render.stages import groom_layer_and_field

POINTS = 400
SAMPLES = 48  # along each segment


def segments(points, radius, counts, rng, n):
    """Points within 0.3-1.6 radii of a random spot on a random span, along random
    directions and along the span's tangent (tilted a little), with windows of
    2-60 % of the radius."""
    curve = np.repeat(np.arange(len(counts)), counts)
    starts = np.flatnonzero(curve[:-1] == curve[1:])
    i = rng.choice(starts, n)
    u = rng.uniform(0.0, 1.0, n)[:, None]
    tangent = points[i + 1] - points[i]
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    offset = rng.normal(size=(n, 3))
    offset -= (offset * tangent).sum(1, keepdims=True) * tangent
    offset /= np.linalg.norm(offset, axis=1, keepdims=True)
    r = radius[i] * rng.uniform(0.3, 1.6, n)
    at = (1.0 - u) * points[i] + u * points[i + 1] + offset * r[:, None]
    direction = rng.normal(size=(n, 3))
    along = rng.uniform(size=n) < 0.4
    direction[along] = tangent[along] + 0.15 * direction[along]
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    window = radius[i] * rng.uniform(0.02, 0.6, n)
    return at.astype(np.float32), direction.astype(np.float32), window.astype(np.float32)


def end_segments(points, radius, counts, rng, n):
    """Points within 0.3-1 radii of a skeleton's last node, up to 0.6 radii before or
    past it, along random directions, with windows of 5-60 % of the radius: where the
    closest point reaches the skeleton's end and stops moving."""
    last = np.cumsum(counts) - 1
    e = rng.choice(last, n)
    tangent = points[e] - points[e - 1]
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    offset = rng.normal(size=(n, 3))
    offset /= np.linalg.norm(offset, axis=1, keepdims=True)
    at = points[e] + tangent * (radius[e] * rng.uniform(-0.6, 0.6, n))[:, None]
    at += offset * (radius[e] * rng.uniform(0.3, 1.0, n))[:, None]
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    window = radius[e] * rng.uniform(0.05, 0.6, n)
    return at.astype(np.float32), direction.astype(np.float32), window.astype(np.float32)


def check_bounds(layer, field, points, radius, counts, seed, pick=segments, count=POINTS, covered=0.5):
    rng = np.random.default_rng(seed)
    p, d, window = pick(points, radius, counts, rng, count)
    f0, slope, lip, curvature, kink = layer.march_bounds(p, d, window)
    s = window[:, None] * np.linspace(0.0, 1.0, SAMPLES + 1)[None, 1:]
    samples = (p[:, None, :] + s[..., None] * d[:, None, :]).reshape(-1, 3).astype(np.float32)
    f = field.value(samples).reshape(s.shape).astype(np.float64)
    f0 = f0.astype(np.float64)[:, None]
    slack = 1e-5 * (1.0 + np.abs(f0))  # float evaluation of f at the samples
    assert np.all(np.abs(f - f0) <= lip[:, None].astype(np.float64) * s + slack)
    bounded = np.isfinite(curvature)
    reached = (f > -field.threshold + 1e-6).any(axis=1)  # some kernel reaches the segment
    assert (bounded & reached).sum() > covered * count, (bounded.sum(), reached.sum())
    m = curvature[bounded, None].astype(np.float64)
    rise = f[bounded] - f0[bounded] - (slope + kink)[bounded, None] * s[bounded]
    assert np.all(rise <= 0.5 * m * s[bounded] ** 2 + slack[bounded])
    # The same check with an eighth of M fails somewhere: the bound is not vacuous.
    assert np.any(rise > 0.5 * (m / 8.0) * s[bounded] ** 2 + slack[bounded])


@pytest.mark.parametrize("primitive", ["curve", "span"])
@pytest.mark.parametrize("seed", [3, 4, 5, 6])
def test_march_bounds_hold_random_grooms(seed, primitive):
    (points, counts, radius, _), layer, field = groom_layer_and_field(
        random_groom(seed, curves=8, nodes=7), primitive
    )
    check_bounds(layer, field, points, radius, counts, seed)


def test_march_bounds_hold_side_tail(examples_dir):
    stage = open_stage(examples_dir / "side-tail" / "shot.usda")
    scene = read_scene(stage, 13.0, file="side-tail", resolution=(320, 180))
    (layer,) = build_layers(scene, "lipschitz")
    (h,) = scene.hair
    field = pcore.BlobbyField(h.points, h.counts, h.radius, h.weight, h.threshold, h.spline, "exact", "curve")
    check_bounds(layer, field, h.points, h.radius, h.counts, seed=21)


@pytest.mark.parametrize("primitive", ["curve", "span"])
@pytest.mark.parametrize("seed", [2, 8])
def test_march_bounds_hold_at_skeleton_ends(seed, primitive):
    # These grooms have segments at their tips where f' rises past f'(0) + M s by the
    # kink alone (one each in 2,000, found by search): the bound must hold there too.
    (points, counts, radius, _), layer, field = groom_layer_and_field(
        random_groom(seed, curves=8, nodes=7), primitive
    )
    check_bounds(layer, field, points, radius, counts, seed, pick=end_segments, count=2000)


def bent_groom(seed: int, curves: int = 8, nodes: int = 9, radius: float = 0.02) -> Skeletons:
    """Skeletons bending on arcs only 3-6 radii wide, their nodes unevenly spaced
    (a spline through them speeds up and slows down): S'' is large along S' but its
    part normal to S' stays below |S'|^2 / r_max, so the second-order bounds hold."""
    rng = np.random.default_rng(seed)
    points, radii = [], []
    for _ in range(curves):
        bend = radius * rng.uniform(3.0, 6.0)
        u, v = np.linalg.qr(rng.normal(size=(3, 3)))[0][:, :2].T
        gaps = rng.uniform(0.25, 0.5, nodes - 1) * np.where(np.arange(nodes - 1) % 2 == 0, 1.0, 2.0)
        angle = np.concatenate([[0.0], np.cumsum(gaps)])
        centre = rng.uniform(-0.05, 0.05, 3)
        points.append(centre + bend * (np.cos(angle)[:, None] * u + np.sin(angle)[:, None] * v))
        radii.append(np.full(nodes, radius) * rng.uniform(0.9, 1.1, nodes))
    return Skeletons(
        path="/Groom/Bent",
        points=np.concatenate(points),
        counts=np.full(curves, nodes),
        radius=np.concatenate(radii),
        weight=np.ones(curves * nodes),
        threshold=0.35,
    )


@pytest.mark.parametrize("seed", [11, 12])
def test_march_bounds_hold_on_tight_bends(seed):
    # Tight, unevenly paced bends: the spans' 1 / A bound takes only the part of S''
    # normal to S' (spline.cpp), so a quarter of the segments near them have a finite
    # M (with all of S'', 12-21 %), and it holds. (Spans shorter than the radius put
    # several parts of a curve within reach of most points, where M is +inf.)
    (points, counts, radius, _), layer, field = groom_layer_and_field(bent_groom(seed))
    check_bounds(layer, field, points, radius, counts, seed, covered=0.25)
