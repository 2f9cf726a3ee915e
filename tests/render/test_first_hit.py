"""The lipschitz march's safe steps never step past the first surface crossing: on
seeded random rays through the test grooms (rays aimed through the tubes, rays
grazing along a tube near its iso surface and where neighbouring wisps merge,
rays across a tube's edge through a thin sliver of it or just past it),
every hit it returns lies within the hit tolerance of the first inside sample of a
dense reference march (neither past it nor short of it by more), and every ray it
calls a miss has no inside sample at all. The one allowance is the marcher's stated smallest step
(1/8 of the tolerance, marcher.hpp): an inside run no longer than that may be
stepped over, and the test counts those to show they stay rare."""

from __future__ import annotations

import numpy as np
import pytest

from celhair._core import procedurals as pcore
from celhair._core import render as core
from celhair.fileio import open_stage
from celhair.render.renderer import build_layers, march_settings
from celhair.render.scene import read_scene
from tests.procedurals.grooms import random_groom
from tests.render.stages import groom_layer_and_field

RESOLUTION = (320, 180)
RAYS = 240  # per kind of ray and groom
REFERENCE_STEP = 0.25  # the dense reference's step, in the marcher's smallest steps


def curve_of_nodes(counts: np.ndarray) -> np.ndarray:
    return np.repeat(np.arange(len(counts)), counts)


def rays_through(points, radius, rng, n):
    """Rays from all sides aimed at random points within 1.5 radii of random nodes."""
    idx = rng.integers(0, len(points), n)
    offset = rng.normal(size=(n, 3))
    offset *= (rng.uniform(0.0, 1.5, n) * radius[idx] / np.linalg.norm(offset, axis=1))[:, None]
    target = points[idx] + offset
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    return target, direction


def rays_grazing(points, radius, counts, iso, rng, n):
    """Rays running along a span at 0.8-1.2 times its isolated iso distance, tilted up
    to ~6 degrees: they skim the tube's surface, and where wisps merge, cross between
    neighbouring tubes."""
    curve = curve_of_nodes(counts)
    starts = np.flatnonzero(curve[:-1] == curve[1:])  # nodes with a next node on the same curve
    i = rng.choice(starts, n)
    tangent = points[i + 1] - points[i]
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = np.cross(tangent, rng.normal(size=(n, 3)))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    tilt = np.cross(tangent, normal) * rng.uniform(-0.1, 0.1, n)[:, None]
    direction = tangent + tilt
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    target = points[i] + normal * (iso[i] * rng.uniform(0.8, 1.2, n))[:, None]
    return target, direction


def rays_silhouette(points, radius, counts, iso, rng, n):
    """Rays across a span (perpendicular to it) passing 0.95-1.05 times its isolated
    iso distance from it: they cross a thin sliver of the tube's edge, or just miss it."""
    curve = curve_of_nodes(counts)
    starts = np.flatnonzero(curve[:-1] == curve[1:])
    i = rng.choice(starts, n)
    u = rng.uniform(0.0, 1.0, n)[:, None]
    tangent = points[i + 1] - points[i]
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    direction = np.cross(tangent, rng.normal(size=(n, 3)))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    offset = np.cross(tangent, direction)
    r = (1.0 - u[:, 0]) * iso[i] + u[:, 0] * iso[i + 1]
    target = (1.0 - u) * points[i] + u * points[i + 1] + offset * (r * rng.uniform(0.95, 1.05, n))[:, None]
    return target, direction


def bbox_interval(origin, direction, lo, hi):
    """[t0, t1] of each ray inside the box lo..hi (t1 < t0 where it misses)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        a = (lo - origin) / direction
        b = (hi - origin) / direction
    t0 = np.nanmax(np.minimum(a, b), axis=1).clip(min=0.0)
    t1 = np.nanmin(np.maximum(a, b), axis=1)
    return t0, t1


def check_first_hits(layer, field, settings, points, radius, weight, counts, threshold, seed):
    rng = np.random.default_rng(seed)
    iso = radius * pcore.iso_fraction(np.ascontiguousarray(weight, dtype=np.float32), threshold)
    # every origin outside the groom's grown bounds
    reach = float(np.linalg.norm(np.ptp(points, axis=0))) + 4.0 * float(radius.max())
    targets, directions = [], []
    for target, direction in (
        rays_through(points, radius, rng, RAYS),
        rays_grazing(points, radius, counts, iso, rng, RAYS),
        rays_silhouette(points, radius, counts, iso, rng, RAYS),
    ):
        targets.append(target)
        directions.append(direction)
    target = np.concatenate(targets)
    direction = np.concatenate(directions)
    origin = target - direction * reach
    origin, direction = origin.astype(np.float32), direction.astype(np.float32)
    ray_length = np.float32(2.0 * reach)
    hit, t_hit, _ = layer.march(origin, direction, ray_length, settings)
    hit = hit.astype(bool)
    assert hit.sum() > len(hit) // 4  # the rays do meet the hair

    # The dense reference: f sampled every REFERENCE_STEP smallest steps over the
    # part of each ray inside the grown bounds of the groom.
    pad = 1.01 * radius.max()
    t0, t1 = bbox_interval(origin, direction, points.min(axis=0) - pad, points.max(axis=0) + pad)
    t1 = np.minimum(t1, ray_length)
    t1 = np.where(hit, np.minimum(t1, t_hit + 2.0 * settings.tolerance * t_hit), t1)
    steps_past, slivers = [], 0
    for r in range(len(origin)):
        if not t1[r] > t0[r]:
            assert not hit[r], (t0[r], t1[r], t_hit[r])
            continue
        h = REFERENCE_STEP * 0.125 * settings.tolerance * max(t0[r], 1e-3)
        ts = np.arange(t0[r], t1[r] + h, h, dtype=np.float64)
        samples = (origin[r] + ts[:, None] * direction[r]).astype(np.float32)
        inside = field.value(samples) >= 0.0
        if not inside.any():
            continue
        first = int(np.argmax(inside))
        t_ref = ts[first]
        # Nor short of it by more than the tolerance: the first crossing lies in
        # (t_ref - h, t_ref], and a hit may be any point within the tolerance of it.
        if hit[r] and first > 0:
            assert t_hit[r] >= ts[first - 1] - settings.tolerance * t_ref * 1.001, (r, t_hit[r], t_ref)
        if hit[r] and t_hit[r] <= t_ref + settings.tolerance * t_ref:
            continue
        # Past the reference's first crossing: allowed only over an inside run no
        # longer than the smallest step.
        run = int(np.argmin(inside[first:])) if not inside[first:].all() else len(inside) - first
        if run * h <= 0.125 * settings.tolerance * t_ref + h:
            slivers += 1
            continue
        steps_past.append((r, bool(hit[r]), float(t_hit[r]), float(t_ref), run * h))
    assert not steps_past, steps_past[:5]
    assert slivers <= len(origin) // 100, slivers


@pytest.mark.parametrize("example", ["side-tail", "split-merge"])
def test_march_never_steps_past_first_crossing_examples(examples_dir, example):
    stage = open_stage(examples_dir / example / "shot.usda")
    scene = read_scene(stage, 13.0, file=example, resolution=RESOLUTION)
    settings = march_settings(scene, "lipschitz")
    (layer,) = build_layers(scene, "lipschitz")
    (h,) = scene.hair
    field = pcore.BlobbyField(h.points, h.counts, h.radius, h.weight, h.threshold, h.spline, "exact", "curve")
    check_first_hits(layer, field, settings, h.points, h.radius, h.weight, h.counts, h.threshold, seed=12)


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_march_never_steps_past_first_crossing_random_grooms(seed):
    sk = random_groom(seed, curves=8, nodes=7)
    (points, counts, radius, weight), layer, field = groom_layer_and_field(sk)
    # The tolerance of a 320-pixel-wide frame with a 45 degree field of view.
    settings = core.MarchSettings(
        mode="lipschitz", paper_step=1e-3, bisection_steps=20, normal_delta=1e-5, tolerance=0.4 * 0.83 / 320
    )
    check_first_hits(layer, field, settings, points, radius, weight, counts, sk.threshold, seed)
