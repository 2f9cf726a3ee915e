"""Seeded random grooms for the procedurals tests: gently bending skeletons (node
spacing about three radii, turning at most ~25 degrees a node) whose radius and
weight vary smoothly, so no tube folds over itself."""

from __future__ import annotations

import numpy as np
from celhair.schemas.skeleton import Skeletons


def random_groom(
    seed: int, curves: int = 6, nodes: int = 6, radius: float = 0.02, path: str = "/Groom/Hair"
) -> Skeletons:
    rng = np.random.default_rng(seed)
    points, radii, weights = [], [], []
    for _ in range(curves):
        start = rng.uniform(-0.05, 0.05, 3)
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        p = [start]
        for _ in range(nodes - 1):
            direction = direction + rng.normal(scale=0.25, size=3)
            direction /= np.linalg.norm(direction)
            p.append(p[-1] + direction * radius * rng.uniform(2.5, 3.5))
        points.append(np.array(p))
        s = np.linspace(0, 1, nodes)
        radii.append(radius * (1.0 + 0.2 * np.sin(2 * np.pi * s + rng.uniform(0, 6))))
        weights.append(1.0 + 0.2 * np.cos(2 * np.pi * s + rng.uniform(0, 6)))
    return Skeletons(
        path=path,
        points=np.concatenate(points),
        counts=np.full(curves, nodes),
        radius=np.concatenate(radii),
        weight=np.concatenate(weights),
        threshold=0.35,
    )


def sample_points(sk: Skeletons, count: int, seed: int) -> np.ndarray:
    """Points near the skeletons (within ~1.3 radii of a node or mid-span) and in their bounds."""
    rng = np.random.default_rng(seed)
    near = count * 3 // 4
    idx = rng.integers(0, sk.node_count, near)
    offset = rng.normal(size=(near, 3))
    offset *= (rng.uniform(0, 1.3, near) * sk.radius[idx] / np.linalg.norm(offset, axis=1))[:, None]
    lo, hi = sk.extent()
    far = rng.uniform(lo, hi, size=(count - near, 3))
    return np.concatenate([sk.points[idx] + offset, far]).astype(np.float32)
