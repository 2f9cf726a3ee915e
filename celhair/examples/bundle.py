"""Bundles of skeletons: many thin skeletons laid around a centre curve so that
together they read as one thick wisp (paper section 5.3, figures 2 and 15)."""

from __future__ import annotations

import numpy as np


def sunflower_disc(count: int) -> np.ndarray:
    """``count`` points spread evenly over the unit disc (Vogel's spiral): (count, 2)."""
    i = np.arange(count, dtype=np.float64)
    radius = np.sqrt((i + 0.5) / count)
    angle = i * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)


def curve_frames(centre: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tangent and two normals along a polyline (rotation-minimising by projection)."""
    tangent = np.gradient(centre, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    up = np.array([0.0, 1.0, 0.0])
    normal = np.empty_like(centre)
    prev = np.cross(tangent[0], up)
    if np.linalg.norm(prev) < 1e-6:
        prev = np.cross(tangent[0], [1.0, 0.0, 0.0])
    for k in range(centre.shape[0]):  # a handful of nodes: a short loop, not per point
        n = prev - tangent[k] * np.dot(prev, tangent[k])
        n /= np.linalg.norm(n)
        normal[k] = prev = n
    binormal = np.cross(tangent, normal)
    return tangent, normal, binormal


def bundle(centre: np.ndarray, offsets: np.ndarray, spread: np.ndarray) -> np.ndarray:
    """Skeleton node positions around ``centre`` (nodes, 3).

    ``offsets`` (skeletons, 2) are unit-disc positions of each skeleton in the
    cross-section; ``spread`` (skeletons, nodes) the cross-section radius each
    skeleton sits at, node by node. Returns (skeletons * nodes, 3).
    """
    _, normal, binormal = curve_frames(centre)
    out = (
        centre[None, :, :]
        + (offsets[:, 0:1] * spread)[:, :, None] * normal[None, :, :]
        + (offsets[:, 1:2] * spread)[:, :, None] * binormal[None, :, :]
    )
    return out.reshape(-1, 3)
