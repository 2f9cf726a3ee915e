"""From a source file to a :class:`~celhair.importers.groom.Groom`: detect the
format, read, drop hairless strands, optionally gather wisps, resample, and
choose radius and weight.

Units and axes assumed per format (``--scale`` sets metres per unit,
``--source-up`` the source's up axis where the format does not fix it):

=========  ==============  ==========================  ===========================
format     metersPerUnit   up axis                     radius
=========  ==============  ==========================  ===========================
.hair      0.01 (cm)       Z                           thickness / 2, else spacing
.data      1 (m)           Y                           spacing
VRM/glTF   1 (m, spec)     Y (spec)                    hitRadius
USD        the stage's     the stage's upAxis          widths / 2, else spacing
=========  ==============  ==========================  ===========================

"spacing" is the closed-surface default of :mod:`celhair.importers.spacing`;
``--radius`` replaces every radius, ``--weight`` every weight (default 1). With
``--wisps`` the source radii are not used: each wisp's radius closes the gaps
between its own representative strands.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from celhair.errors import CelHairError
from celhair.importers import cem_hair, gltf, hairsalon_data
from celhair.importers.detect import detect_format
from celhair.importers.groom import Groom, SkeletonPrim
from celhair.importers.resample import resample_count, resample_tolerance
from celhair.importers.spacing import closing_radius
from celhair.importers.strands import Strands
from celhair.importers.usd_curves import read_curves_stage
from celhair.importers.vrm_springs import read_springs
from celhair.importers.wisps import gather_wisps
from celhair.schemas import DEFAULT_THRESHOLD


@dataclasses.dataclass
class ImportOptions:
    """What ``celhair import`` was asked for (None = the format's default)."""

    nodes: int | None = None
    tolerance: float | None = None
    wisps: int | None = None
    per_wisp: int = 7
    seed: int = 0
    radius: float | None = None
    weight: float = 1.0
    threshold: float = DEFAULT_THRESHOLD
    up: str = "z"
    source_up: str | None = None
    scale: float | None = None

    def check(self) -> None:
        def positive(name: str, value: float | None) -> None:
            if value is not None and (not math.isfinite(value) or value <= 0):
                raise CelHairError(f"--{name} {value} is not a positive number", fix=f"pass --{name} above 0")

        if self.nodes is not None and self.tolerance is not None:
            raise CelHairError(
                "--nodes and --tolerance both given", fix="resample by count or by tolerance, not both"
            )
        if self.nodes is not None and self.nodes < 2:
            raise CelHairError(
                f"--nodes {self.nodes} is too few", fix="ask for at least 2 nodes per skeleton"
            )
        for name in ("tolerance", "radius", "weight", "threshold", "scale"):
            positive(name, getattr(self, name))
        for name in ("up", "source_up"):
            value = getattr(self, name)
            if value is not None and value not in ("y", "z"):
                raise CelHairError(f"--{name.replace('_', '-')} {value!r} is not y or z", fix="pass y or z")


@dataclasses.dataclass
class ImportReport:
    """What was read and made, for the command's summary line."""

    format: str
    strands_read: int
    dropped: int
    prims: int
    curves: int
    nodes: int
    colliders: int


def _resample(strands: Strands, options: ImportOptions) -> Strands:
    if options.nodes is not None:
        return resample_count(strands, options.nodes)
    if options.tolerance is not None:
        return resample_tolerance(strands, options.tolerance)
    return strands


def _radius(strands: Strands, options: ImportOptions, use_source: bool) -> np.ndarray:
    if options.radius is not None:
        return np.full(strands.point_count, options.radius)
    if use_source and "radius" in strands.attributes:
        return strands.attributes["radius"]
    return closing_radius(strands, options.weight, options.threshold, options.seed)


def _strand_prims(strands: Strands, options: ImportOptions, base: str = "Strands") -> list[SkeletonPrim]:
    if options.wisps is not None:
        groups = gather_wisps(strands, options.wisps, options.per_wisp, options.seed)
        named = [(f"Wisp_{i:03d}", g) for i, g in enumerate(groups)]
    else:
        named = [(base, strands)]
    out = []
    for name, group in named:
        group = _resample(group, options)
        radius = _radius(group, options, use_source=options.wisps is None)
        out.append(SkeletonPrim(name, group, radius, np.full(group.point_count, options.weight)))
    return out


def _hairy(strands: Strands) -> tuple[Strands, int]:
    """Strands of at least two points, and how many were dropped."""
    keep = np.flatnonzero(strands.counts >= 2)
    dropped = strands.strand_count - keep.size
    return (strands if dropped == 0 else strands.select(keep)), int(dropped)


FLOAT32_MAX = float(np.finfo(np.float32).max)


def _check_derived(prims: list[SkeletonPrim], colliders: list) -> None:
    """Points, radii and weights are written as float32: every one must be finite
    there (coordinates near 3e38 pass as float64 but give infinite spacings,
    radii and extents), and radii and weights positive."""
    for prim in prims:
        for name, values in (
            ("points", prim.strands.points),
            ("radius", prim.radius),
            ("weight", prim.weight),
            *((f"spring {k}", v) for k, v in prim.strands.attributes.items()),
        ):
            values = np.asarray(values, dtype=np.float64)
            finite = (np.isfinite(values) & (np.abs(values) <= FLOAT32_MAX)).reshape(len(values), -1)
            if not finite.all():
                first = int(np.flatnonzero(~finite.all(axis=1))[0])
                raise CelHairError(
                    f"skeleton {prim.name}: a {name} value is not finite in float32 (first at index {first})",
                    fix="the source's coordinates or sizes are out of range; fix the file or pass --scale",
                )
        extent = np.ptp(prim.strands.points, axis=0) if prim.strands.point_count else np.zeros(3)
        if not (np.isfinite(extent).all() and (extent <= FLOAT32_MAX).all()):
            raise CelHairError(
                f"skeleton {prim.name}: the points span more than float32 can hold",
                fix="the source's coordinates are out of range; fix the file or pass --scale",
            )
        for name, values in (("radius", prim.radius), ("weight", prim.weight)):
            if values.size and not (np.asarray(values) > 0).all():
                raise CelHairError(
                    f"skeleton {prim.name}: a {name} is not positive "
                    f"(first at node {int(np.flatnonzero(~(np.asarray(values) > 0))[0])})",
                    fix=f"fix the source's {name}s or pass --{name}",
                )
    for collider in colliders:
        values = np.append(np.asarray(collider.centre, dtype=np.float64), collider.radius)
        if not (np.isfinite(values).all() and (np.abs(values) <= FLOAT32_MAX).all()):
            raise CelHairError(f"collider {collider.name} is not finite", fix="fix the file's collider")


def build_groom(path: str | Path, options: ImportOptions) -> tuple[Groom, ImportReport]:
    """Read ``path`` and make the groom; nothing is written."""
    options.check()
    path = Path(path)
    fmt = detect_format(path)
    doc = f"celhair import of {path.name}"
    colliders, head, read, dropped = [], np.zeros(3), 0, 0
    try:
        if fmt in ("hair", "data"):
            module = cem_hair if fmt == "hair" else hairsalon_data
            strands = cem_hair.read_hair(path) if fmt == "hair" else hairsalon_data.read_data(path)
            read = strands.strand_count
            strands, dropped = _hairy(strands)
            if strands.strand_count == 0:
                raise CelHairError("no strand has two or more points", fix="pass a file with hair strands")
            prims = _strand_prims(strands, options)
            source_up = options.source_up or module.UP_AXIS
            mpu = options.scale or module.METERS_PER_UNIT
        elif fmt == "gltf":
            if options.wisps is not None:
                raise CelHairError(
                    "--wisps gathers strand hair; a VRM's spring chains are already wisps",
                    fix="leave out --wisps for VRM files",
                )
            rig = read_springs(gltf.read_gltf_json(path), path)
            prims = []
            for group in rig.groups:
                strands = _resample(group.strands, options)
                prims.append(
                    SkeletonPrim(
                        group.name,
                        strands,
                        _radius(strands, options, use_source=True),
                        np.full(strands.point_count, options.weight),
                        spring_source=group.source,
                        colliders=group.colliders,
                    )
                )
                read += group.strands.strand_count
            colliders, head = rig.colliders, rig.head
            source_up, mpu = gltf.UP_AXIS, options.scale or gltf.METERS_PER_UNIT
            doc += f" (VRM {rig.version} spring bones)"
        else:
            source = read_curves_stage(path)
            prims = []
            for curves in source.prims:
                strands, lost = (
                    _hairy(curves.strands) if options.nodes or options.tolerance else (curves.strands, 0)
                )
                read += curves.strands.strand_count
                dropped += lost
                for p in _strand_prims(strands, options, base=curves.path.strip("/")):
                    if options.wisps is not None:
                        p.name = f"{curves.path.strip('/')}/{p.name}"
                    p.spline = curves.spline
                    p.transform = curves.local_to_world
                    prims.append(p)
            source_up = options.source_up or source.up_axis
            mpu = options.scale or source.meters_per_unit
        _check_derived(prims, colliders)
    except CelHairError as exc:
        raise exc.located(file=path) from None
    groom = Groom(prims, colliders, head, source_up, options.up, mpu, doc, options.threshold)
    report = ImportReport(
        format=fmt,
        strands_read=read,
        dropped=dropped,
        prims=len(prims),
        curves=sum(p.strands.strand_count for p in prims),
        nodes=sum(p.strands.point_count for p in prims),
        colliders=len(colliders),
    )
    return groom, report
