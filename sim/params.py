"""Dynamics parameters: ``CelHairDynamicsAPI`` read from a skeleton prim.

Every value has the schema's fallback (``schemas/schema.usda``), so a prim without
the API simulates with the defaults. Units are SI except ``wisp_reach`` (stage
units, like the skeleton's points).

Minimal USD::

    def BasisCurves "SideTail" (prepend apiSchemas = ["CelHairBlobbyAPI", "CelHairDynamicsAPI"]) {
        uniform token celhair:dynamics:integrator = "rk4"
        uniform int celhair:dynamics:rootedNodes = 2
        uniform bool celhair:dynamics:twoRingSprings = false
    }
"""

from __future__ import annotations

import dataclasses
import math

from pxr import Usd

from celhair.errors import CelHairError

DYNAMICS_API = "CelHairDynamicsAPI"
PREFIX = "celhair:dynamics:"
INTEGRATORS = ("bdf2", "implicitEuler", "rk4")
INTERPOLATIONS = ("linear", "cubicHermite")
SPRING_KINDS = ("mainAux", "auxRing", "mainMain", "mainAuxNeighbor", "auxNeighbor", "twoRing")
DEFAULT_TIME_STEP = {"rk4": 1e-4, "implicitEuler": 1.0 / 1200.0, "bdf2": 1.0 / 600.0}

# python field -> USD property name (without the prefix)
_NAMES = {
    "integrator": "integrator",
    "time_step": "timeStep",
    "mass_per_node": "massPerNode",
    "damping": "damping",
    "rooted_nodes": "rootedNodes",
    "two_ring_springs": "twoRingSprings",
    "balance_rest_lengths": "balanceRestLengths",
    "force_epsilon": "forceEpsilon",
    "cg_tolerance": "cgTolerance",
    "cg_max_iterations": "cgMaxIterations",
    "gravity": "gravity",
    "root_interpolation": "rootInterpolation",
    "wisp_stiffness": "wispStiffness",
    "wisp_reach": "wispReach",
    "collisions": "collisions",
}


def _fallback(name: str):
    """The schema's fallback for a dynamics property (the single source of defaults)."""
    definition = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(DYNAMICS_API)
    if definition is None:  # the plugin is registered by `import celhair`
        raise CelHairError(f"the {DYNAMICS_API} schema is not registered", fix="import celhair first")
    return definition.GetAttributeFallbackValue(PREFIX + name)


@dataclasses.dataclass
class DynamicsParams:
    """The simulation parameters of one skeleton prim (see ``CelHairDynamicsAPI``)."""

    integrator: str = "bdf2"
    time_step: float = 0.0  # s; 0 = the integrator's default
    mass_per_node: float = 3e-4  # kg
    damping: float = 1.6e-4  # kg/s
    rooted_nodes: int = 1
    stiffness: dict[str, float] = dataclasses.field(default_factory=dict)  # kind -> N/m
    two_ring_springs: bool = True
    balance_rest_lengths: bool = True
    force_epsilon: float = 1e-6  # N
    cg_tolerance: float = 1e-4  # relative residual of each substep's CG solve
    cg_max_iterations: int = 100
    gravity: float = 9.80665  # m/s^2
    root_interpolation: str = "linear"
    wisp_stiffness: float = 0.0  # N/m
    wisp_reach: float = 0.02  # stage units
    collisions: bool = True

    @classmethod
    def defaults(cls) -> DynamicsParams:
        """The schema's fallback values."""
        values = {field: _fallback(name) for field, name in _NAMES.items()}
        values["stiffness"] = {kind: float(_fallback(f"stiffness:{kind}")) for kind in SPRING_KINDS}
        return cls(**values)._normalised()

    @property
    def dt(self) -> float:
        """The substep limit in seconds."""
        return self.time_step if self.time_step > 0 else DEFAULT_TIME_STEP[self.integrator]

    def _normalised(self) -> DynamicsParams:
        for name in (
            "time_step",
            "mass_per_node",
            "damping",
            "force_epsilon",
            "cg_tolerance",
            "gravity",
            "wisp_stiffness",
            "wisp_reach",
        ):
            setattr(self, name, float(getattr(self, name)))
        self.rooted_nodes = int(self.rooted_nodes)
        self.cg_max_iterations = int(self.cg_max_iterations)
        self.stiffness = {k: float(v) for k, v in self.stiffness.items()}
        for name in ("two_ring_springs", "balance_rest_lengths", "collisions"):
            setattr(self, name, bool(getattr(self, name)))
        self.integrator, self.root_interpolation = str(self.integrator), str(self.root_interpolation)
        return self

    def replace(self, **changes) -> DynamicsParams:
        """A copy with some values changed (``stiffness`` entries merge)."""
        stiffness = {**self.stiffness, **changes.pop("stiffness", {})}
        return dataclasses.replace(self, stiffness=stiffness, **changes)._normalised()

    def problems(self) -> list[tuple[str, str]]:
        """(what, fix) for every bad value; empty when the parameters are usable."""
        out = []

        def bad(name: str, what: str, fix: str) -> None:
            out.append((f"{PREFIX}{name} = {what}", fix))

        if self.integrator not in INTEGRATORS:
            bad("integrator", repr(self.integrator), f"use one of {', '.join(INTEGRATORS)}")
        if self.root_interpolation not in INTERPOLATIONS:
            bad("rootInterpolation", repr(self.root_interpolation), f"use one of {', '.join(INTERPOLATIONS)}")
        checks = (
            ("timeStep", self.time_step, lambda v: v >= 0, "author a step of 0 (automatic) or more seconds"),
            ("massPerNode", self.mass_per_node, lambda v: v > 0, "author a mass greater than zero"),
            ("damping", self.damping, lambda v: v >= 0, "author damping of zero or more"),
            ("forceEpsilon", self.force_epsilon, lambda v: v >= 0, "author zero or more"),
            ("cgTolerance", self.cg_tolerance, lambda v: v > 0, "author a tolerance greater than zero"),
            ("cgMaxIterations", self.cg_max_iterations, lambda v: v >= 1, "author 1 or more iterations"),
            ("gravity", self.gravity, lambda v: v >= 0, "author zero or more"),
            ("wispStiffness", self.wisp_stiffness, lambda v: v >= 0, "author zero or more"),
            ("wispReach", self.wisp_reach, lambda v: v >= 0, "author zero or more"),
        )
        for name, value, ok, fix in checks:
            if not (math.isfinite(value) and ok(value)):
                bad(name, f"{value:g}", fix)
        for kind in SPRING_KINDS:
            value = self.stiffness.get(kind, float("nan"))
            if not (math.isfinite(value) and value >= 0):
                bad(f"stiffness:{kind}", f"{value:g}", "author a spring constant of zero or more N/m")
        if self.rooted_nodes < 1:
            bad("rootedNodes", str(self.rooted_nodes), "root at least the first node of every skeleton")
        return out


def read_params(prim: Usd.Prim, file: str | None = None) -> DynamicsParams:
    """The dynamics parameters of a skeleton prim (schema fallbacks where unauthored).

    Raises a CelHairError naming the prim for a value out of range.
    """
    params = DynamicsParams.defaults()
    values = {}
    for field, name in _NAMES.items():
        attr = prim.GetAttribute(PREFIX + name)
        if attr and attr.HasAuthoredValue():
            values[field] = attr.Get()
    stiffness = {}
    for kind in SPRING_KINDS:
        attr = prim.GetAttribute(f"{PREFIX}stiffness:{kind}")
        if attr and attr.HasAuthoredValue():
            stiffness[kind] = attr.Get()
    params = params.replace(stiffness=stiffness, **values)
    for what, fix in params.problems():
        raise CelHairError(what, file=file, prim=str(prim.GetPath()), fix=fix)
    return params
