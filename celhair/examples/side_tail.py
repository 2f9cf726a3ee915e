"""``side-tail``: the paper's side tail (figures 14 and 15).

48 skeletons of 12 nodes, gathered into one thick wisp tied at the side of the
head: narrow at the tie, fuller in the middle, drawn together at the tip. The
shot sways the head left and right for the simulator. The tail carries
``CelHairDynamicsAPI`` (its first two nodes sit in the tie, inside the head, so
they are rooted) and the head sphere is a collider (``PhysicsCollisionAPI``).
"""

from __future__ import annotations

import numpy as np
from pxr import Sdf

from celhair.examples.bundle import bundle, sunflower_disc
from celhair.examples.stage import HAIR, HEAD_RADIUS, SKULL
from celhair.schemas.skeleton import Skeletons
from celhair.usd_specs import prepend_api_schema

SKELETONS = 48
NODES = 12
LENGTH = 0.40  # metres, tie to tip
THRESHOLD = 0.35
PRIM = f"{HAIR}/SideTail"
DOC = "celhair example side-tail: a side tail of 48 skeletons gathered into one thick wisp (paper fig. 15)."

# CelHairDynamicsAPI values authored on the tail (the rest are the schema's fallbacks).
DYNAMICS = {"celhair:dynamics:rootedNodes": (Sdf.ValueTypeNames.Int, 2)}

CAMERA_EYE = (0.0, -1.6, 1.40)
CAMERA_TARGET = (0.12, 0.0, 1.38)


def centre_curve() -> np.ndarray:
    """The tail's centre line in head space: out from the tie, then down."""
    s = np.linspace(0.0, 1.0, NODES)
    tie = np.array([HEAD_RADIUS * 0.92, 0.0, HEAD_RADIUS * 0.35])
    x = tie[0] + 0.035 * np.sin(np.pi * np.minimum(s * 1.6, 1.0)) + 0.03 * s
    y = tie[1] + 0.015 * s
    z = tie[2] + 0.02 * np.sin(np.pi * s * 0.5) - LENGTH * s**1.1
    return np.stack([x, y, z], axis=1)


def skeletons() -> Skeletons:
    s = np.linspace(0.0, 1.0, NODES)
    # Cross-section radius: tight at the tie, full in the middle, gathered at the tip.
    spread = 0.008 + 0.032 * np.sin(np.pi * s) ** 0.7 * (1.0 - 0.35 * s)
    offsets = sunflower_disc(SKELETONS)
    points = bundle(centre_curve(), offsets, np.tile(spread, (SKELETONS, 1)))
    radius = np.tile(0.016 * (1.0 - 0.55 * s), SKELETONS)
    return Skeletons(
        path=PRIM,
        points=points,
        counts=np.full(SKELETONS, NODES),
        radius=radius,
        weight=np.ones(SKELETONS * NODES),
        threshold=THRESHOLD,
    )


def author_dynamics(layer: Sdf.Layer) -> None:
    """Apply CelHairDynamicsAPI to the tail and make the head sphere a collider."""
    with Sdf.ChangeBlock():
        tail = layer.GetPrimAtPath(PRIM)
        prepend_api_schema(tail, "CelHairDynamicsAPI")
        for name, (type_name, value) in DYNAMICS.items():
            attr = Sdf.AttributeSpec(tail, name, type_name, Sdf.VariabilityUniform)
            attr.default = value
        prepend_api_schema(layer.GetPrimAtPath(SKULL), "PhysicsCollisionAPI")
