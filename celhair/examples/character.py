"""``character``: a stylised anime head with a full hairstyle (paper figures 14-15).

The head is an ellipsoid cranium (semi-axes ``HEAD_AXES``, face towards -Y, Z up)
whose lower half narrows into a jaw; a neck and shoulders sit below it, static,
while the head turns and nods. Hair is 210 skeletons in six prims under
``/Character/Head/Hair``:

=============  =========  =============================================================
prim           skeletons  shape
=============  =========  =============================================================
Bangs          56         7 wisps over the forehead, each drawn to a point at its tip
SideLeft/      24 + 24    3 wisps in front of each ear, hanging to the jaw, merged
SideRight                 into one lock that splits into points at its tips
Back           72         9 wisps over the back of the head, hanging to the nape,
                          merged into one mass with a pointed tip per wisp
TwinTails      32         two tails tied high at the back, out and down
Ahoge          2          the upright lock on the crown
=============  =========  =============================================================

Every wisp is a bundle of skeletons laid on the scalp: its centre line runs
from a root on the cranium along a meridian at a height ``lift`` above the
ellipsoid, then hangs; skeletons sit across it in a symmetric pattern, so the
style is mirror-symmetric about x = 0 (the right side is the left mirrored).
Roots lie on the cranium ellipsoid, every other node outside it (the head mesh
lies inside the ellipsoid: its jaw only narrows it).

Dynamics: ``CelHairDynamicsAPI`` on each prim, rest lengths balanced against
gravity (eq. 28) so the style keeps its shape, the first nodes rooted, wisp
springs so wisps hold together while tips and tails swing. The cranium (a
sphere inscribed in it), the neck and the shoulders are colliders
(``PhysicsCollisionAPI``; the sphere and capsules have purpose ``guide``, so
renders show the meshes).

The shot turns the head (+-25 degrees) and nods it (+-10 degrees) over 2 s at
24 fps; ``/Cameras/Main`` frames the head at 16:9 (1280x720), and
``/Cameras/ThreeQuarter`` views it from 40 degrees to its left.
"""

from __future__ import annotations

import math

import numpy as np
from pxr import Gf, Sdf, Vt

from celhair.examples.stage import (
    CHARACTER,
    FIRST_FRAME,
    FPS,
    HAIR,
    HEAD,
    HEAD_CENTRE,
    LOOKS,
    SKULL,
    _xform_ops,
)
from celhair.schemas.skeleton import Skeletons
from celhair.usd_specs import attribute_spec, define_prim_spec, prepend_api_schema

HEAD_AXES = (0.082, 0.092, 0.100)  # cranium semi-axes (x ear to ear, y face to back, z), metres
THRESHOLD = 0.35
NODES = 10
BANG_TIP_WEIGHT = 0.06  # x 8 skeletons = 0.48, just over the threshold
DOC = "celhair example character: an anime head with bangs, side locks, back hair, twin tails and an ahoge."

FACE = f"{HEAD}/Face"
EYES = (f"{HEAD}/EyeLeft", f"{HEAD}/EyeRight")
BODY = f"{CHARACTER}/Body"
NECK = f"{BODY}/Neck"
SHOULDERS = f"{BODY}/Shoulders"
NECK_COLLIDER = f"{BODY}/NeckCollider"
SHOULDER_COLLIDER = f"{BODY}/ShoulderCollider"
SKIN_MATERIAL = f"{LOOKS}/SkinToon"

NECK_RADIUS, NECK_TOP, NECK_BOTTOM = 0.034, -0.05, -0.2  # head space z of the neck's ends
SHOULDER_AXES, SHOULDER_Z = (0.17, 0.075, 0.055), -0.21  # ellipsoid semi-axes, centre z

PRIM_NAMES = ("Bangs", "SideLeft", "SideRight", "Back", "TwinTails", "Ahoge")

# Per prim: CelHairDynamicsAPI values (the rest are the schema's fallbacks).
DYNAMICS = {
    "Bangs": {"rootedNodes": 3, "wispStiffness": 4.0},
    "SideLeft": {"rootedNodes": 2, "wispStiffness": 4.0},
    "SideRight": {"rootedNodes": 2, "wispStiffness": 4.0},
    "Back": {"rootedNodes": 2, "wispStiffness": 4.0},
    "TwinTails": {"rootedNodes": 2, "wispStiffness": 2.0},
    "Ahoge": {"rootedNodes": 4, "wispStiffness": 0.0},
}

CAMERA_EYE = (0.0, -1.05, 1.515)
CAMERA_TARGET = (0.0, 0.0, 1.50)
THREE_QUARTER = "/Cameras/ThreeQuarter"
THREE_QUARTER_DEGREES = 40.0
RESOLUTION = (1280, 720)
TURN_DEGREES, NOD_DEGREES = 25.0, 10.0
# The key light 60 degrees up (from the front, right of the camera), so that the
# angel ring (the highlight band at the light's latitude, eq. 18) crosses the crown.
LIGHT_ROTATE = (30.0, 0.0, 25.0)

# Cross-section of every wisp: (across, out) positions in the unit disc, symmetric
# under across -> -across, so mirrored wisps are the same set of skeletons.
WISP_PATTERN = np.array(
    [
        (-0.85, 0.0),
        (-0.28, 0.0),
        (0.28, 0.0),
        (0.85, 0.0),
        (-0.55, 0.6),
        (0.55, 0.6),
        (-0.55, -0.6),
        (0.55, -0.6),
    ]
)
TAIL_PATTERN = np.concatenate(
    [
        [(0.0, 0.0)],
        [(0.45 * math.cos(a), 0.45 * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 6, endpoint=False)],
        [(0.9 * math.cos(a), 0.9 * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 9, endpoint=False)],
    ]
)


# ---- the cranium ------------------------------------------------------------


def cranium_value(points: np.ndarray) -> np.ndarray:
    """(x/a)^2 + (y/b)^2 + (z/c)^2 in head space: < 1 inside the cranium ellipsoid."""
    return np.sum((np.asarray(points) / np.asarray(HEAD_AXES)) ** 2, axis=-1)


def _scalp_point(theta, phi, lift) -> np.ndarray:
    """A point at height ``lift`` above the cranium: polar angle ``theta`` from +Z,
    azimuth ``phi`` from the face (-Y) towards the character's left (+X)."""
    a, b, c = HEAD_AXES
    theta, phi, lift = np.broadcast_arrays(theta, phi, lift)
    return np.stack(
        [
            (a + lift) * np.sin(theta) * np.sin(phi),
            -(b + lift) * np.sin(theta) * np.cos(phi),
            (c + lift) * np.cos(theta),
        ],
        axis=-1,
    )


def _resample(polyline: np.ndarray, count: int) -> np.ndarray:
    """``count`` points evenly spaced by arc length along a dense polyline."""
    seg = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    at = np.linspace(0.0, arc[-1], count)
    return np.stack([np.interp(at, arc, polyline[:, k]) for k in range(3)], axis=1)


def lock_centre(phi: float, theta_root: float, theta_end: float, lift: float, hang: float) -> np.ndarray:
    """A lock's centre line: from the scalp at ``theta_root`` along the meridian
    ``phi`` at height ``lift`` (rising from 0 at the root) to ``theta_end``, then
    ``hang`` metres straight down, drifting slightly outwards."""
    t = np.linspace(0.0, 1.0, 200)
    theta = theta_root + (theta_end - theta_root) * t
    rise = lift * np.minimum(t / 0.12, 1.0) ** 0.5
    over = _scalp_point(theta, phi, rise)
    if hang <= 0.0:
        return _resample(over, NODES)
    end = over[-1]
    outward = np.array([end[0], end[1], 0.0])
    outward /= max(np.linalg.norm(outward), 1e-9)
    u = np.linspace(0.0, 1.0, 200)[1:]
    down = end + np.outer(u, [0.0, 0.0, -hang]) + np.outer(0.012 * u**1.5, outward)
    return _resample(np.concatenate([over, down]), NODES)


def _across_and_out(centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors along a lock: across it on the scalp, and out of the scalp."""
    tangent = np.gradient(centre, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = centre / np.asarray(HEAD_AXES) ** 2  # the ellipsoid's gradient direction
    normal[:, 2] = np.where(centre[:, 2] < 0.0, 0.0, normal[:, 2])  # hanging: out is horizontal
    across = np.cross(tangent, normal)
    across /= np.linalg.norm(across, axis=1, keepdims=True)
    out = np.cross(across, tangent)
    return across, out


def wisp(centre: np.ndarray, width: np.ndarray, thickness: np.ndarray, pattern=WISP_PATTERN) -> np.ndarray:
    """Skeleton nodes (len(pattern) * nodes, 3) of a wisp around ``centre``:
    ``width``/``thickness`` (per node) are the cross-section's half extents."""
    across, out = _across_and_out(centre)
    pts = (
        centre[None]
        + (pattern[:, 0:1] * width[None])[..., None] * across[None]
        + (pattern[:, 1:2] * thickness[None])[..., None] * out[None]
    )
    pts[:, 0] = centre[0]  # every skeleton of a wisp starts at its root on the scalp
    return pts.reshape(-1, 3)


def mirrored(points: np.ndarray) -> np.ndarray:
    return points * np.array([-1.0, 1.0, 1.0])


# ---- the hairstyle -----------------------------------------------------------


def _skeletons(name: str, wisps: list[np.ndarray], radius: list[np.ndarray], weight=None) -> Skeletons:
    """One prim's skeletons; ``weight`` (per node along a skeleton) defaults to 1."""
    counts = np.full(sum(len(w) // NODES for w in wisps), NODES)
    weight = np.ones(NODES) if weight is None else np.asarray(weight)
    return Skeletons(
        path=f"{HAIR}/{name}",
        points=np.concatenate(wisps),
        counts=counts,
        radius=np.concatenate(radius),
        weight=np.tile(weight, len(counts)),
        threshold=THRESHOLD,
    )


def _symmetric(phis: list[float], build) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Wisps at azimuths ``phis`` (>= 0) and their mirror images (phi = 0 once)."""
    wisps, radii = [], []
    for phi in phis:
        points, radius = build(phi)
        wisps.append(points)
        radii.append(radius)
        if phi > 1e-9:
            wisps.append(mirrored(points))
            radii.append(radius)
    return wisps, radii


def bangs() -> Skeletons:
    """Seven wisps from the crown over the forehead, each gathered to a point."""
    s = np.linspace(0.0, 1.0, NODES)

    def build(phi):
        k = round(abs(phi) / 0.3)
        theta_end = 1.33 - (0.07 if k % 2 else 0.0) - 0.03 * k
        centre = lock_centre(phi, 0.10, theta_end, 0.011, 0.0)
        width = 0.016 * np.sin(np.pi * np.minimum(0.15 + s, 1.0)) ** 0.6 + 0.002
        width = width * (1.0 - s**2)  # drawn to a point at the tip
        thickness = 0.004 * (1.0 - s**2)
        radius = np.tile(0.011 * (1.0 - 0.75 * s**1.5), len(WISP_PATTERN))
        return wisp(centre, width, thickness), radius

    wisps, radii = _symmetric([0.0, 0.3, 0.6, 0.9], build)
    # The wisp's skeletons meet at its tip: their weights fall so that together
    # they only just reach the threshold there, and the tip is a point.
    weight = 1.0 - (1.0 - BANG_TIP_WEIGHT) * s**3
    return _skeletons("Bangs", wisps, radii, weight)


def lock_profile(s: np.ndarray, tip: float) -> np.ndarray:
    """A lock's width along its skeletons (0 at the root, 1 over its length): full
    from near the root down to ``tip``, then drawn to a point at the end, so that
    neighbouring wisps merge into one lock and split only at their tips."""
    rise = np.minimum(s / 0.15, 1.0) ** 0.5
    fall = np.clip((1.0 - s) / (1.0 - tip), 0.0, 1.0) ** 0.7
    return rise * fall


def _side_wisp(phi: float, hang: float, s: np.ndarray):
    centre = lock_centre(phi, 0.25, 1.62, 0.012, hang)
    width = 0.021 * lock_profile(s, 0.8) + 0.001
    thickness = 0.005 * (1.0 - 0.6 * s**2)
    radius = np.tile(0.012 * (1.0 - 0.5 * s**4), len(WISP_PATTERN))
    return wisp(centre, width, thickness), radius


def side_locks() -> tuple[Skeletons, Skeletons]:
    """Three wisps in front of each ear, hanging to the jaw (left = +X): wide enough,
    and their radius kept over the hang, that their fields merge into one lock down
    to the last fifth of its length, where each wisp is drawn to a point."""
    s = np.linspace(0.0, 1.0, NODES)
    left = [_side_wisp(phi, hang, s) for phi, hang in ((1.05, 0.11), (1.35, 0.09), (1.65, 0.10))]
    pts = [p for p, _ in left]
    radius = [r for _, r in left]
    return _skeletons("SideLeft", pts, radius), _skeletons("SideRight", [mirrored(p) for p in pts], radius)


def back() -> Skeletons:
    """Nine wisps over the back of the head, hanging to the nape."""
    s = np.linspace(0.0, 1.0, NODES)

    def build(offset):
        phi = math.pi + offset
        k = round(abs(offset) / 0.3)
        hang = 0.13 - 0.012 * k
        centre = lock_centre(phi, 0.18, 1.7, 0.012, hang)
        width = 0.025 * lock_profile(s, 0.8) + 0.001
        thickness = 0.006 * (1.0 - 0.6 * s**2)
        radius = np.tile(0.013 * (1.0 - 0.5 * s**4), len(WISP_PATTERN))
        return wisp(centre, width, thickness), radius

    wisps, radii = _symmetric([0.0, 0.3, 0.6, 0.9, 1.2], build)
    return _skeletons("Back", wisps, radii)


def twin_tails() -> Skeletons:
    """Two tails tied high at the back of the head, out, then down behind the shoulders."""
    s = np.linspace(0.0, 1.0, NODES)
    theta, phi = 0.95, 2.35
    tie = _scalp_point(theta, phi, 0.0)
    outward = tie / np.asarray(HEAD_AXES) ** 2
    outward /= np.linalg.norm(outward)
    # Out from the tie, then down, swinging out and back.
    centre = (
        tie
        + np.outer(0.05 * np.sin(0.5 * np.pi * np.minimum(s * 2.5, 1.0)), outward)
        + np.outer(s**1.2, [0.09, 0.05, -0.30])
    )
    width = 0.006 + 0.022 * np.sin(np.pi * np.minimum(s * 1.3, 1.0)) ** 0.6 * (1.0 - 0.5 * s)
    radius = np.tile(0.012 * (1.0 - 0.5 * s), len(TAIL_PATTERN))
    left = wisp(centre, width, width, TAIL_PATTERN)
    return _skeletons("TwinTails", [left, mirrored(left)], [radius, radius])


def ahoge() -> Skeletons:
    """Two skeletons rising from the crown and curling forward."""
    s = np.linspace(0.0, 1.0, NODES)
    root = _scalp_point(0.2, math.pi, 0.0)
    arc = np.stack([0.003 * s, -0.05 * np.sin(1.9 * s) - 0.01 * s, 0.04 * np.sin(2.4 * s)], axis=1)
    left = root + arc
    radius = np.tile(0.008 * (1.0 - 0.7 * s), 2)
    return _skeletons("Ahoge", [left, mirrored(left)], [radius])


def hairstyle() -> list[Skeletons]:
    """Every prim of the style, in ``PRIM_NAMES`` order."""
    left, right = side_locks()
    return [bangs(), left, right, back(), twin_tails(), ahoge()]


# ---- meshes -----------------------------------------------------------------


def _ellipsoid_grid(axes, lon: int = 64, lat: int = 32) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points, face vertex counts and indices of a quad-grid ellipsoid with pole triangles."""
    theta = np.linspace(0.0, np.pi, lat + 1)[1:-1]
    phi = np.linspace(0.0, 2.0 * np.pi, lon, endpoint=False)
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    ring = np.stack(
        [st * np.cos(phi), st * np.sin(phi), np.broadcast_to(ct, st.shape * np.array([1, lon]))], -1
    )
    points = np.concatenate([[[0.0, 0.0, 1.0]], ring.reshape(-1, 3), [[0.0, 0.0, -1.0]]]) * np.asarray(axes)
    south = len(points) - 1
    j = np.arange(lon)
    faces = [np.stack([np.zeros(lon, int), 1 + j, 1 + (j + 1) % lon], 1)]
    quads = []
    for i in range(lat - 2):
        a, b = 1 + i * lon + j, 1 + i * lon + (j + 1) % lon
        quads.append(np.stack([a, a + lon, b + lon, b], 1))
    last = 1 + (lat - 2) * lon
    faces.append(np.stack([last + j, np.full(lon, south), last + (j + 1) % lon], 1))
    counts = np.concatenate([np.full(lon, 3), np.full(lon * (lat - 2), 4), np.full(lon, 3)])
    indices = np.concatenate([faces[0].reshape(-1), np.concatenate(quads).reshape(-1), faces[1].reshape(-1)])
    return points, counts, indices


def head_points(points: np.ndarray) -> np.ndarray:
    """The cranium grid pulled in below the eyes into a jaw and chin (never outside it)."""
    p = np.array(points, dtype=np.float64)
    t = np.clip(-p[:, 2] / HEAD_AXES[2], 0.0, 1.0)
    p[:, 0] *= 1.0 - 0.38 * t**1.5
    p[:, 1] *= np.where(p[:, 1] < 0.0, 1.0 - 0.12 * t**2, 1.0 - 0.3 * t)
    return p


def _mesh(layer: Sdf.Layer, path: str, points, counts, indices, colour, translate=(0.0, 0.0, 0.0)) -> None:
    spec = define_prim_spec(layer, path, "Mesh")
    names = Sdf.ValueTypeNames
    _xform_ops(spec, translate=translate)
    attribute_spec(
        spec, "points", names.Point3fArray, Vt.Vec3fArray.FromNumpy(np.asarray(points, np.float32))
    )
    attribute_spec(
        spec, "faceVertexCounts", names.IntArray, Vt.IntArray.FromNumpy(np.asarray(counts, np.int32))
    )
    attribute_spec(
        spec, "faceVertexIndices", names.IntArray, Vt.IntArray.FromNumpy(np.asarray(indices, np.int32))
    )
    attribute_spec(spec, "subdivisionScheme", names.Token, "catmullClark", uniform=True)
    attribute_spec(spec, "orientation", names.Token, "rightHanded", uniform=True)
    lo, hi = np.min(points, axis=0), np.max(points, axis=0)
    attribute_spec(spec, "extent", names.Float3Array, Vt.Vec3fArray([Gf.Vec3f(*lo), Gf.Vec3f(*hi)]))
    attribute_spec(spec, "primvars:displayColor", names.Color3fArray, Vt.Vec3fArray([Gf.Vec3f(*colour)]))


def _cylinder(radius: float, z0: float, z1: float, lon: int = 32, rings: int = 8):
    phi = np.linspace(0.0, 2.0 * np.pi, lon, endpoint=False)
    z = np.linspace(z1, z0, rings + 1)
    points = np.stack(
        [
            np.tile(radius * np.cos(phi), rings + 1),
            np.tile(radius * np.sin(phi), rings + 1),
            np.repeat(z, lon),
        ],
        1,
    )
    j = np.arange(lon)
    quads = [
        np.stack([i * lon + j, (i + 1) * lon + j, (i + 1) * lon + (j + 1) % lon, i * lon + (j + 1) % lon], 1)
        for i in range(rings)
    ]
    indices = np.concatenate(quads).reshape(-1)
    return points, np.full(lon * rings, 4), indices


# The hair's CelHairToon look (fields of render.toon.ToonMaterial).
HAIR_LOOK = dict(
    t_specular=0.96, c_diffuse=(0.42, 0.22, 0.17), c_shade=(0.23, 0.11, 0.09), c_specular=(0.42, 0.36, 0.33)
)
SKIN = (0.99, 0.87, 0.78)
SKIN_SHADE = (0.93, 0.7, 0.64)
EYE_COLOUR = (0.22, 0.16, 0.35)


def author_body(layer: Sdf.Layer) -> None:
    """Face, eyes, neck and shoulders meshes with a skin toon material, and the colliders."""
    from celhair.render.toon import ToonMaterial, author_binding, author_toon_material

    names = Sdf.ValueTypeNames
    grid, counts, indices = _ellipsoid_grid(HEAD_AXES)
    with Sdf.ChangeBlock():
        _mesh(layer, FACE, head_points(grid), counts, indices, SKIN)
        a, b, c = HEAD_AXES
        for path, side in zip(EYES, (1.0, -1.0), strict=True):
            x, z = 0.031 * side, -0.012
            y = -b * math.sqrt(1.0 - (x / a) ** 2 - (z / c) ** 2) + 0.0035
            eye, ecounts, eindices = _ellipsoid_grid((0.011, 0.003, 0.016), 24, 12)
            _mesh(layer, path, eye, ecounts, eindices, EYE_COLOUR, translate=(x, y, z))
        define_prim_spec(layer, BODY, "Xform")
        neck = _cylinder(NECK_RADIUS, NECK_BOTTOM, NECK_TOP)
        _mesh(layer, NECK, *neck, SKIN, translate=HEAD_CENTRE)
        shoulders = _ellipsoid_grid(SHOULDER_AXES, 48, 24)
        centre = (HEAD_CENTRE[0], HEAD_CENTRE[1], HEAD_CENTRE[2] + SHOULDER_Z)
        _mesh(layer, SHOULDERS, *shoulders, (0.25, 0.3, 0.45), translate=centre)

        # Colliders: a sphere inscribed in the cranium, capsules for neck and shoulders.
        skull = layer.GetPrimAtPath(SKULL)
        skull.attributes["radius"].default = float(min(HEAD_AXES))
        r = float(min(HEAD_AXES))
        skull.attributes["extent"].default = Vt.Vec3fArray([(-r, -r, -r), (r, r, r)])
        attribute_spec(skull, "purpose", names.Token, "guide", uniform=True)
        prepend_api_schema(skull, "PhysicsCollisionAPI")
        for path, axis, radius, height, z in (
            (
                NECK_COLLIDER,
                "Z",
                NECK_RADIUS,
                NECK_TOP - NECK_BOTTOM - 2 * NECK_RADIUS,
                0.5 * (NECK_TOP + NECK_BOTTOM),
            ),
            (SHOULDER_COLLIDER, "X", SHOULDER_AXES[2], 2 * (SHOULDER_AXES[0] - SHOULDER_AXES[2]), SHOULDER_Z),
        ):
            spec = define_prim_spec(layer, path, "Capsule")
            _xform_ops(spec, translate=(HEAD_CENTRE[0], HEAD_CENTRE[1], HEAD_CENTRE[2] + z))
            attribute_spec(spec, "axis", names.Token, axis, uniform=True)
            attribute_spec(spec, "radius", names.Double, float(radius))
            attribute_spec(spec, "height", names.Double, float(height))
            half = 0.5 * height + radius
            ext = [(-radius, -radius, -radius), (radius, radius, radius)]
            k = "XYZ".index(axis)
            ext[0] = tuple(-half if i == k else v for i, v in enumerate(ext[0]))
            ext[1] = tuple(half if i == k else v for i, v in enumerate(ext[1]))
            attribute_spec(spec, "extent", names.Float3Array, Vt.Vec3fArray(ext))
            attribute_spec(spec, "purpose", names.Token, "guide", uniform=True)
            prepend_api_schema(spec, "PhysicsCollisionAPI")
    skin = ToonMaterial(
        t_specular=1.0,
        t_diffuse=0.22,
        c_specular=(0.0, 0.0, 0.0),
        c_diffuse=SKIN,
        c_shade=SKIN_SHADE,
        outline_color=(0.45, 0.25, 0.2),
    )
    author_toon_material(layer, SKIN_MATERIAL, skin)
    for path in (FACE, NECK):
        author_binding(layer, path, SKIN_MATERIAL)


def author_dynamics(layer: Sdf.Layer) -> None:
    """CelHairDynamicsAPI on every hair prim (balanced rest lengths are the default)."""
    with Sdf.ChangeBlock():
        for name, values in DYNAMICS.items():
            spec = layer.GetPrimAtPath(f"{HAIR}/{name}")
            prepend_api_schema(spec, "CelHairDynamicsAPI")
            attribute_spec(
                spec, "celhair:dynamics:balanceRestLengths", Sdf.ValueTypeNames.Bool, True, uniform=True
            )
            attribute_spec(
                spec,
                "celhair:dynamics:rootedNodes",
                Sdf.ValueTypeNames.Int,
                values["rootedNodes"],
                uniform=True,
            )
            attribute_spec(
                spec,
                "celhair:dynamics:wispStiffness",
                Sdf.ValueTypeNames.Double,
                values["wispStiffness"],
                uniform=True,
            )


# ---- the shot ---------------------------------------------------------------


def head_motion(time_code: float):
    """Head (translate, rotateXYZ degrees): one turn left and right over 2 s, two nods."""
    t = (time_code - FIRST_FRAME) / FPS
    turn = TURN_DEGREES * math.sin(math.pi * t)
    nod = NOD_DEGREES * math.sin(2.0 * math.pi * t)
    return HEAD_CENTRE, (nod, 0.0, turn)


def three_quarter_eye() -> tuple[float, float, float]:
    angle = math.radians(THREE_QUARTER_DEGREES)
    dx, dy = CAMERA_EYE[0] - CAMERA_TARGET[0], CAMERA_EYE[1] - CAMERA_TARGET[1]
    return (
        CAMERA_TARGET[0] + dx * math.cos(angle) - dy * math.sin(angle),
        CAMERA_TARGET[1] + dx * math.sin(angle) + dy * math.cos(angle),
        CAMERA_EYE[2],
    )
