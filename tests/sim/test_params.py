"""CelHairDynamicsAPI: registered, documented, read with its fallbacks, bad values refused."""

from __future__ import annotations

import pytest
from pxr import Sdf, Usd, UsdGeom

from celhair.errors import CelHairError
from celhair.schemas import PLUGIN_DIR
from celhair.sim.params import DYNAMICS_API, INTEGRATORS, SPRING_KINDS, DynamicsParams, read_params
from celhair.sim.simulation import Simulation
from tests.sim.shots import make_shot, sway, tail_skeletons


def test_the_api_is_a_documented_single_apply_schema_for_basis_curves():
    definition = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(DYNAMICS_API)
    assert definition is not None
    assert Usd.SchemaRegistry.GetSchemaKind(DYNAMICS_API) == Usd.SchemaKind.SingleApplyAPI
    names = definition.GetPropertyNames()
    for kind in SPRING_KINDS:
        assert f"celhair:dynamics:stiffness:{kind}" in names
    layer = Sdf.Layer.FindOrOpen(str(PLUGIN_DIR / "schema.usda"))
    cls = layer.GetPrimAtPath(f"/{DYNAMICS_API}")
    assert len(cls.documentation) > 200
    for prop in cls.properties:
        assert len(prop.documentation) > 60, prop.name
        assert prop.variability == Sdf.VariabilityUniform
    stage = Usd.Stage.CreateInMemory()
    assert UsdGeom.BasisCurves.Define(stage, "/Hair").GetPrim().CanApplyAPI(DYNAMICS_API)
    assert not UsdGeom.Mesh.Define(stage, "/Mesh").GetPrim().CanApplyAPI(DYNAMICS_API)
    tokens = definition.GetPropertyDefinition("celhair:dynamics:integrator").GetMetadata("allowedTokens")
    assert list(tokens) == list(INTEGRATORS)


def test_defaults_come_from_the_schema_and_authored_values_win():
    stage = Usd.Stage.CreateInMemory()
    prim = UsdGeom.BasisCurves.Define(stage, "/Hair").GetPrim()
    defaults = read_params(prim)
    assert defaults == DynamicsParams.defaults()
    assert defaults.integrator == "bdf2" and defaults.dt == pytest.approx(1 / 600)
    assert defaults.balance_rest_lengths and defaults.two_ring_springs and defaults.force_epsilon == 1e-6
    prim.ApplyAPI(DYNAMICS_API)
    prim.GetAttribute("celhair:dynamics:integrator").Set("rk4")
    prim.GetAttribute("celhair:dynamics:stiffness:twoRing").Set(3.0)
    params = read_params(prim)
    assert params.integrator == "rk4" and params.dt == 1e-4
    assert params.stiffness["twoRing"] == 3.0 and params.stiffness["mainAux"] == defaults.stiffness["mainAux"]


@pytest.mark.parametrize(
    "name, value", [("massPerNode", 0.0), ("damping", -1.0), ("rootedNodes", 0), ("stiffness:auxRing", -2.0)]
)
def test_bad_values_are_refused_with_the_prim_named(name, value):
    stage = Usd.Stage.CreateInMemory()
    prim = UsdGeom.BasisCurves.Define(stage, "/Hair").GetPrim()
    prim.ApplyAPI(DYNAMICS_API)
    prim.GetAttribute(f"celhair:dynamics:{name}").Set(value)
    with pytest.raises(CelHairError) as err:
        read_params(prim, "groom.usda")
    assert "groom.usda: /Hair" in str(err.value) and name in str(err.value)


def test_the_solver_settings_that_reach_cpp_are_the_schemas():
    definition = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(DYNAMICS_API)
    defaults = DynamicsParams.defaults()
    assert defaults.cg_tolerance == definition.GetAttributeFallbackValue("celhair:dynamics:cgTolerance")
    assert defaults.cg_max_iterations == definition.GetAttributeFallbackValue(
        "celhair:dynamics:cgMaxIterations"
    )
    skeletons = tail_skeletons(3)
    runs = {}
    for cap in (None, 1):
        dynamics = {"integrator": "implicitEuler", "rootedNodes": 2} | (
            {"cgMaxIterations": cap} if cap else {}
        )
        stage = make_shot(skeletons, last_frame=4, head=sway(0.08, 0.8), dynamics=dynamics)
        runs[cap] = Simulation(stage, 0, 4).run()
    solves = runs[1].steps * len(skeletons.counts)  # one CG solve per substep and skeleton
    assert runs[1].cg_iterations <= solves  # an authored cap of 1 reached the solver
    assert runs[None].cg_iterations > runs[None].steps * len(skeletons.counts)  # the schema's cap did
