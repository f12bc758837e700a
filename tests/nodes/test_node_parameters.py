"""One default and one range per setting: a parameter any node declares under a scenario key has the scenario's.

The scenario (``core.scenario.SCENARIO_PARAMS``) owns every setting's default and range; a node that declares a
parameter of the same name (the simulator's render and motion settings, the planner's seed, ...) declares it with
that default and range (a per-axis list, as the simulator's ``motion_sigma_deg``, has the scenario's one value as its
one element). The parameter tables are read as the nodes declare them; no node is started.
"""
from __future__ import annotations

import dataclasses

import pytest

from avr_nodes.core.params import Param
from avr_nodes.core.policy import POLICY_NAMES
from avr_nodes.core.scenario import SCENARIO_PARAMS, Scenario
from avr_nodes.core.views import ViewLimits
from avr_nodes.nodes import view_set_camera, viewpoint_driver
from avr_nodes.nodes.belief_fusion import BeliefFusionNode
from avr_nodes.nodes.feature_extractor import FeatureExtractorNode
from avr_nodes.nodes.planner import coordinator
from avr_nodes.nodes.termination import TerminationNode
from avr_nodes.nodes.viewpoint_policy import ViewpointPolicyNode

sim_node = pytest.importorskip("avr_sim.sim_node")  # needs pybullet
robot_node = pytest.importorskip("avr_sim.robot_node")

#: every node's parameter table, as the node declares it
NODE_PARAMETERS: dict[str, tuple[Param, ...]] = {
    "simulator": sim_node.PARAMETERS,
    "feature_extractor": FeatureExtractorNode.parameters(),
    "belief_fusion": BeliefFusionNode.parameters(),
    "viewpoint_policy": ViewpointPolicyNode.parameters(),
    "termination": TerminationNode.parameters(),
    "viewpoint_driver": viewpoint_driver.PARAMETERS,
    "view_set_camera": view_set_camera.PARAMETERS,
    "planner": coordinator.PARAMETERS,
    "robot": robot_node.PARAMETERS,  # the stand-in robot: its camera's settings
}

SCENARIO_KEYS = frozenset(f.name for f in dataclasses.fields(Scenario)) - {"name"}
DEFAULTS = Scenario()
FLAT_LIMITS = ViewLimits.from_settings(DEFAULTS.view_azimuth_sectors, DEFAULTS.view_elevation_band).flat_settings()


def scenario_rule(name: str) -> tuple[object, float | None, float | None, tuple[object, ...] | None] | None:
    """The scenario's (default, lo, hi, choices) of key ``name``; None: the scenario has no plain rule for it."""
    if name in SCENARIO_PARAMS:
        p = SCENARIO_PARAMS[name]
        return p.default, p.lo, p.hi, p.choices
    if name == "policy":  # checked in Scenario.validate against the policy names
        return DEFAULTS.policy, None, None, tuple(POLICY_NAMES)
    return None


def differences(node: str, param: Param) -> list[str]:
    """What differs between ``node``'s ``param`` and the scenario's setting of that name."""
    name = param.name
    if name in ("view_azimuth_sectors", "view_elevation_band"):
        # flat lists on the wire; the default must mean the scenario's (every view); ViewLimits checks the values
        return [] if param.default == FLAT_LIMITS[name] else [
            f"{node}: {name} default {param.default!r} is not the scenario's {FLAT_LIMITS[name]!r}"]
    rule = scenario_rule(name)
    if rule is None:
        return [f"{node}: {name} is a scenario key without a Param in core.scenario.SCENARIO_PARAMS"]
    default, lo, hi, choices = rule
    got = param.default[0] if param.dynamic and isinstance(param.default, list) and len(param.default) == 1 \
        else param.default
    out = []
    if got != default or type(got) is not type(default):
        out.append(f"{node}: {name} default {param.default!r} is not the scenario's {default!r}")
    if (param.lo, param.hi, param.choices) != (lo, hi, choices):
        out.append(f"{node}: {name} allows {param.allowed()}, the scenario "
                   f"{Param(name, default, '', lo, hi, choices).allowed()}")  # type: ignore[arg-type]
    return out


def test_every_node_parameter_named_as_a_scenario_key_has_the_scenarios_default_and_range():
    shared = [(node, p) for node, table in NODE_PARAMETERS.items() for p in table if p.name in SCENARIO_KEYS]
    # the simulator declares the render and motion settings, the planner the seed (the test must see them)
    names = {(node, p.name) for node, p in shared}
    assert {("simulator", "motion_sigma_deg"), ("simulator", "fixed_elevation_deg"), ("simulator", "image_width"),
            ("simulator", "radius"), ("planner", "seed"), ("view_set_camera", "radius"), ("robot", "fov_deg")} <= names
    wrong = [line for node, p in shared for line in differences(node, p)]
    assert not wrong, "\n".join(wrong)


def test_a_differing_default_or_range_is_reported():
    sigma = next(p for p in sim_node.PARAMETERS if p.name == "motion_sigma_deg")
    assert differences("simulator", sigma) == []
    assert differences("simulator", dataclasses.replace(sigma, default=[2.0])) == [
        "simulator: motion_sigma_deg default [2.0] is not the scenario's 1.0"]
    assert "allows in [0, 45.0], the scenario in [0, 90]" in differences(
        "simulator", dataclasses.replace(sigma, hi=45.0))[0]
    assert differences("x", Param("n_particles", 10, "")) == [
        "x: n_particles is a scenario key without a Param in core.scenario.SCENARIO_PARAMS"]


def test_the_simulator_node_runs_the_scenario_when_given_its_settings_or_its_file():
    """The planner gives ``width`` / ``height``; a scenario file gives ``image_width`` / ``image_height``: either
    makes the Simulator's arguments the scenario's (nothing given: the scenario's defaults)."""
    from avr_nodes.assembly import simulator_settings
    from avr_sim.simulator import simulator_arguments

    node_defaults = {p.name: p.default for p in sim_node.PARAMETERS}
    s = Scenario.load("figures")
    from_planner = simulator_arguments({**node_defaults, **simulator_settings(s)})
    wanted = simulator_arguments(simulator_settings(s))
    assert {k: from_planner[k] for k in wanted} == wanted
    from_file = simulator_arguments({**node_defaults, **{k: v for k, v in s.to_params().items()
                                                          if k in node_defaults}})
    assert (from_file["width"], from_file["fixed_elevation"], from_file["motion_sigma_deg"]) == (
        s.image_width, s.fixed_elevation_deg, s.motion_sigma_deg)
    alone = simulator_arguments(node_defaults)
    assert (alone["width"], alone["fixed_elevation"], alone["motion_sigma_deg"]) == (
        DEFAULTS.image_width, DEFAULTS.fixed_elevation_deg, [DEFAULTS.motion_sigma_deg])
