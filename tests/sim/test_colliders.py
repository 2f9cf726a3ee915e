"""Sphere and capsule colliders: three-vrm's exact distances, and no main mass inside a
collider after any substep, also when the collider moves fast."""

from __future__ import annotations

import math

import numpy as np
import pytest

from celhair._core import sim as core
from celhair.sim.colliders import capsule_distance, sphere_distance
from celhair.sim.simulation import Simulation
from tests.sim.oracle import TIGHT_CG
from tests.sim.shots import make_shot, tail_skeletons


@pytest.mark.parametrize("impl", ["cpp", "numpy"])
def test_three_vrm_sphere_distances(impl):
    """Sphere r 1 at (1,0,0); object r 1 at (2,1,0): sqrt(2) - 2; with offset (0,0,-1): sqrt(3) - 2."""
    obj = np.array([[2.0, 1.0, 0.0]])
    for centre, want in (((1.0, 0.0, 0.0), math.sqrt(2) - 2), ((1.0, 0.0, -1.0), math.sqrt(3) - 2)):
        if impl == "cpp":
            dist, direction = core.sphere_distances(obj, centre, 1.0, 1.0)
            np.testing.assert_allclose(direction[0], (obj[0] - centre) / np.linalg.norm(obj[0] - centre))
        else:
            dist = sphere_distance(obj, centre, 1.0, 1.0)
        assert dist[0] == pytest.approx(want, abs=1e-6)
        assert dist[0] == pytest.approx(-0.585786 if centre[2] == 0 else -0.267949, abs=1e-6)


@pytest.mark.parametrize("impl", ["cpp", "numpy"])
def test_three_vrm_capsule_distances(impl):
    """Capsule from offset (-1,0,0) to tail (1,1,1), r 1, objects r 1 near the head, near the
    tail and between the ends; and a zero-length capsule at (1,0,0) acting as a sphere."""
    cases = [
        ((-1.0, 0.0, 0.0), (1.0, 1.0, 1.0), (-2.0, 0.0, 1.0), -0.585786, (-1.0, 0.0, 1.0)),
        ((-1.0, 0.0, 0.0), (1.0, 1.0, 1.0), (3.0, 0.0, 0.0), 0.44949, (2.0, -1.0, -1.0)),
        ((-1.0, 0.0, 0.0), (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), -1.42265, (1.0, -1.0, -1.0)),
        ((1.0, 0.0, 0.0), (1.0, 0.0, 0.0), (2.0, 1.0, 0.0), -0.585786, (1.0, 1.0, 0.0)),
    ]
    exact = [math.sqrt(2) - 2, math.sqrt(6) - 2, math.sqrt(3) / 3 - 2, math.sqrt(2) - 2]
    for (a, b, p, rounded, direction), want in zip(cases, exact, strict=True):
        points = np.array([p])
        if impl == "cpp":
            dist, dirs = core.capsule_distances(points, a, b, 1.0, 1.0)
            np.testing.assert_allclose(dirs[0], np.array(direction) / np.linalg.norm(direction), atol=1e-12)
        else:
            dist = capsule_distance(points, a, b, 1.0, 1.0)
        assert dist[0] == pytest.approx(want, abs=1e-12)
        assert dist[0] == pytest.approx(rounded, abs=1e-5)


def chain_over(collider: str, speed: float) -> tuple[core.System, np.ndarray, np.ndarray, callable]:
    """A horizontal chain of 12 masses rooted at one end, falling under gravity onto a
    collider that rises through it at ``speed`` m/s. Returns system, x, v, distance(t, x)."""
    n = 12
    x = np.zeros((3, n))
    x[0] = np.linspace(-0.3, 0.3, n)
    kin = np.full(n, -1, dtype=np.int32)
    kin[0] = 0
    system = core.System(
        np.full(n, 0.002),
        kin,
        np.ones(n, dtype=np.uint8),
        np.arange(n - 1, dtype=np.int32),
        np.arange(1, n, dtype=np.int32),
        np.full(n - 1, 50.0),
        np.full(n - 1, 0.6 / (n - 1)),
        np.array([0, n], dtype=np.int64),
        (0.0, 0.0, -9.8),
        0.001,
        0.0,
    )
    times = np.linspace(0.0, 0.5, 13)
    system.set_root_track(times, np.tile(x[:, 0], (times.size, 1)), "linear")
    height = -0.25 + speed * times  # the collider's centre rises
    if collider == "sphere":
        spheres = np.stack([np.full_like(times, 0.05), 0 * times, height, np.full_like(times, 0.12)], axis=1)
        system.set_collider_track(times, spheres, np.zeros((times.size, 0)), "linear")

        def distance(t, pts):
            return sphere_distance(pts, (0.05, 0.0, np.interp(t, times, height)), 0.12)
    else:
        a = np.stack([np.full_like(times, -0.2), 0 * times, height], axis=1)
        b = np.stack([np.full_like(times, 0.25), 0 * times, height + 0.05], axis=1)
        capsules = np.concatenate([a, b, np.full((times.size, 1), 0.06)], axis=1)
        system.set_collider_track(times, np.zeros((times.size, 0)), capsules, "linear")

        def distance(t, pts):
            h = np.interp(t, times, height)
            return capsule_distance(pts, (-0.2, 0.0, h), (0.25, 0.0, h + 0.05), 0.06)

    return system, x, np.zeros_like(x), distance


@pytest.mark.parametrize("collider", ["sphere", "capsule"])
@pytest.mark.parametrize("method, dt", [("rk4", 1e-4), ("bdf2", 1 / 600), ("implicitEuler", 1 / 1200)])
@pytest.mark.parametrize("speed", [0.2, 3.0])
def test_no_main_mass_inside_a_collider_after_any_substep(collider, method, dt, speed):
    system, x, v, distance = chain_over(collider, speed)
    steps = int(round(0.3 / dt))
    contacts = 0
    worst = np.inf
    for k in range(steps):
        stats = system.advance(x, v, k * dt, (k + 1) * dt, dt, method, *TIGHT_CG)
        contacts += stats["contacts"]
        worst = min(worst, distance((k + 1) * dt, x[:, 1:].T).min())
    assert contacts > 0  # the chain really met the collider
    assert worst >= 0.0


def test_colliders_in_a_shot_move_with_their_transforms():
    """The head jerks sideways into a shoulder sphere: the skull (a PhysicsCollisionAPI sphere
    under the moving head Xform) and the shoulder keep every free main mass outside."""

    def jerk(t):
        s = min(t / 0.1, 1.0)
        return (0.15 * (3 * s * s - 2 * s**3), 0.0, 1.55), (0.0, 0.0, 0.0)

    stage = make_shot(
        tail_skeletons(2),
        last_frame=12,
        head=jerk,
        dynamics={"rootedNodes": 2},
        spheres={"Skull": 0.1},
        world_spheres={"Shoulder": ((0.33, 0.0, 1.28), 0.1)},
    )
    sim = Simulation(stage, 0, 12)
    assert sim.colliders.paths == ["/Character/Head/Skull", "/Character/Shoulder"]
    result = sim.run()
    assert result.contacts > 0
    local = result.points["/Character/Head/Hair/Tail"]  # head-local; the head only translates
    head = np.array([jerk(f / 24.0)[0] for f in result.frames])
    world = local + head[:, None, :]
    free = np.tile(np.arange(12) >= 2, 2)
    for frame in range(len(result.frames)):
        assert sphere_distance(world[frame, free], head[frame], 0.1).min() >= -1e-6
        assert sphere_distance(world[frame, free], (0.33, 0.0, 1.28), 0.1).min() >= -1e-6
    untouched = Simulation(stage, 0, 12, overrides={"collisions": False}).run()
    world_free = untouched.points["/Character/Head/Hair/Tail"] + head[:, None, :]
    assert sphere_distance(world_free[:, free].reshape(-1, 3), (0.33, 0.0, 1.28), 0.1).min() < -0.005
