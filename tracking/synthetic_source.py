"""A synthetic depth source: two fingertips on scripted paths, for tests and demos.

Each fingertip is a sphere of radius ``finger_radius`` (8 mm; the finger behind it,
pointing at the sensor, is not drawn); a palm plane sits ``palm_offset`` (7 cm)
behind the tips and a wall at ``wall_depth`` (1.2 m).
Depth is exact ray-sphere / ray-plane intersection (vectorised numpy), with
optional seeded noise and holes.

The default script (``SyntheticSource()``), 30 fps: frames 0-4 show no hand,
5-84 two fingertips whose midpoint sweeps an arc of about 12 cm while their
separation narrows from 4 cm to 2 cm, 85-89 no hand again. Under the headless
rule (a stroke while two fingertips are seen) that is one stroke.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np

from celhair.tracking.depth_frame import DepthFrame, Intrinsics

SR305_LIKE = Intrinsics(640, 480, 476.007, 476.007, 313.683, 242.755)


@dataclasses.dataclass
class SyntheticScene:
    """What one synthetic frame shows: tip centres (camera space, metres) or None."""

    tips: list[np.ndarray]
    finger_radius: float = 0.008
    palm_offset: float = 0.07
    wall_depth: float = 1.2


def render_depth(scene: SyntheticScene, intrinsics: Intrinsics) -> np.ndarray:
    """Depth (H, W) float32 in metres of a scene: nearest hit along each pixel's ray."""
    k = intrinsics
    u = np.arange(k.width, dtype=np.float64)
    v = np.arange(k.height, dtype=np.float64)
    # ray direction with z = 1 per pixel: depth = t for an intersection at parameter t
    dx = ((u - k.cx) / k.fx)[None, :]
    dy = ((v - k.cy) / k.fy)[:, None]
    depth = np.full((k.height, k.width), scene.wall_depth, dtype=np.float64)
    r = scene.finger_radius
    if scene.tips:
        tips = np.array(scene.tips, dtype=np.float64)
        # the palm: a plane behind the tips, over a box around them
        palm_z = tips[:, 2].max() + scene.palm_offset
        lo, hi = tips[:, :2].min(0) - 0.05, tips[:, :2].max(0) + 0.05
        x, y = dx * palm_z, dy * palm_z
        palm = (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1])
        depth = np.where(palm, np.minimum(depth, palm_z), depth)
        for c in tips:
            # |t d - c|^2 = r^2 with d = (dx, dy, 1): a t^2 - 2 b t + (|c|^2 - r^2) = 0
            a = dx * dx + dy * dy + 1.0
            b = dx * c[0] + dy * c[1] + c[2]
            disc = b * b - a * (c @ c - r * r)
            hit = disc >= 0
            t = (b - np.sqrt(np.where(hit, disc, 0.0))) / a
            depth = np.where(hit & (t > 0), np.minimum(depth, t), depth)
    return depth.astype(np.float32)


def default_script(frame: int, frames: int = 90) -> list[np.ndarray]:
    """Tip centres of the default script at a frame (empty when no hand is shown)."""
    if frame < 5 or frame >= frames - 5:
        return []
    s = (frame - 5) / (frames - 11)
    angle = np.deg2rad(-40 + 80 * s)
    mid = np.array([0.12 * np.sin(angle), -0.04 + 0.05 * (1 - np.cos(angle)), 0.62 + 0.03 * s])
    half = 0.02 - 0.01 * s
    offset = np.array([half * np.cos(angle + 0.3), half * np.sin(angle + 0.3), 0.0])
    return [mid - offset, mid + offset]


class SyntheticSource:
    """Frames rendered from a script: ``script(frame) -> [tip centres]``."""

    live = False

    def __init__(
        self,
        script=default_script,
        frames: int = 90,
        fps: float = 30.0,
        intrinsics: Intrinsics = SR305_LIKE,
        *,
        noise: float = 0.0,
        holes: float = 0.0,
        seed: int = 0,
    ) -> None:
        self.script = script
        self.frames = frames
        self.fps = fps
        self.intrinsics = intrinsics
        self.noise = noise
        self.holes = holes
        self.seed = seed
        self.name = "synthetic"
        self.events = []

    def scene(self, frame: int) -> SyntheticScene:
        tips = self.script(frame)
        return SyntheticScene([np.asarray(t, dtype=np.float64) for t in tips])

    def __len__(self) -> int:
        return self.frames

    def __iter__(self) -> Iterator[DepthFrame]:
        rng = np.random.default_rng(self.seed)
        for i in range(self.frames):
            depth = render_depth(self.scene(i), self.intrinsics)
            if self.noise > 0:
                depth = depth + rng.normal(0.0, self.noise, depth.shape).astype(np.float32)
            if self.holes > 0:
                depth[rng.random(depth.shape) < self.holes] = 0.0
            yield DepthFrame(depth, i / self.fps, self.intrinsics, i)

    def close(self) -> None:
        pass
