"""``split-merge``: one thick wisp whose tips split (paper figures 12 and 13).

Seven skeletons of 12 nodes hang from the front of the head. The variant set
``tips`` holds two shapes of the same skeletons: ``gathered`` (every tip drawn
together: one wisp) and ``spread`` (three skeletons bent away near the tip: the
wisp's end splits into strands).
"""

from __future__ import annotations

import numpy as np

from celhair.examples.bundle import bundle
from celhair.examples.stage import HAIR, HEAD_RADIUS
from celhair.schemas.skeleton import Skeletons

SKELETONS = 7
NODES = 12
LENGTH = 0.26
THRESHOLD = 0.35
PRIM_NAME = "Wisp"
VARIANT_SET = "tips"
VARIANTS = ("gathered", "spread")
DOC = "celhair example split-merge: one wisp of 7 skeletons, tips gathered or spread (paper figs. 12-13)."

CAMERA_EYE = (0.05, -1.1, 1.50)
CAMERA_TARGET = (0.0, -0.08, 1.47)


def centre_curve() -> np.ndarray:
    """Down the front of the head and out in front of the face, in head space."""
    s = np.linspace(0.0, 1.0, NODES)
    x = 0.02 * s
    y = -HEAD_RADIUS * 0.55 - 0.07 * np.sin(np.pi * s * 0.6)
    z = HEAD_RADIUS * 0.8 - LENGTH * s
    return np.stack([x, y, z], axis=1)


def skeletons(variant: str) -> Skeletons:
    """The wisp in one of the two variants."""
    s = np.linspace(0.0, 1.0, NODES)
    angle = np.arange(SKELETONS - 1) * 2.0 * np.pi / (SKELETONS - 1)
    offsets = np.concatenate([[[0.0, 0.0]], np.stack([np.cos(angle), np.sin(angle)], axis=1)])
    gathered = 0.003 + 0.009 * np.sin(np.pi * np.minimum(s * 1.3, 1.0)) ** 0.8
    spread = np.tile(gathered, (SKELETONS, 1))
    if variant == "spread":
        tip = np.clip((s - 0.45) / 0.55, 0.0, 1.0) ** 1.5
        for k in (1, 3, 5):  # every other ring skeleton fans out near the tip
            spread[k] = gathered + 0.075 * tip
    elif variant != "gathered":
        raise ValueError(f"unknown variant {variant!r}")
    points = bundle(centre_curve(), offsets, spread)
    radius = np.tile(0.016 * (1.0 - 0.5 * s), SKELETONS)
    return Skeletons(
        path=f"{HAIR}/{PRIM_NAME}",
        points=points,
        counts=np.full(SKELETONS, NODES),
        radius=radius,
        weight=np.ones(SKELETONS * NODES),
        threshold=THRESHOLD,
    )
