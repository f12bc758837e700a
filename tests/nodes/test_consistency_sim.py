"""The simulator with another scenario's settings beside cups nodes: the planner refuses with a message naming
the setting, and no episode starts, no decision is published (avr_sim's simulator node, cups pipeline)."""
from __future__ import annotations

import subprocess

import pytest
from rclpy.parameter import Parameter

from avr_interfaces import topics
from avr_nodes.nodes import components
from avr_nodes.nodes.planner import PlannerNode, StepError, make_graph_nodes, run
from support.nodes_harness import quick_cups, spinning
from support.reliability_harness import Probe
from support.ros import installed

pytestmark = [pytest.mark.ros, pytest.mark.sim]


@pytest.fixture(scope="module")
def cups(tmp_path_factory):
    pytest.importorskip("pybullet")
    pipe = quick_cups(tmp_path_factory.mktemp("cache"))
    yield pipe, components.from_pipeline(pipe)
    pipe.close()


def _refused(parts, ctx, extra_nodes=()):
    """Run the planner on ``parts`` beside the recognition nodes; the StepError it refuses with, and the probe."""
    nodes = [*extra_nodes, *make_graph_nodes(parts, ctx, "random", with_simulator=False)]
    planner = PlannerNode(parts, context=ctx, parameter_overrides=[Parameter("startup_timeout", value=60.0)])
    probe = Probe(ctx, watched=(topics.DECISION, topics.EPISODE, topics.SIM_RESET, topics.MOVE))
    with spinning(ctx, [*nodes, planner, probe.node]):
        with pytest.raises(StepError) as refused:
            run(planner, 1, 0, "recognize", None, printer=lambda _: None)
    assert not any(probe.got[t.name] for t in (topics.DECISION, topics.EPISODE, topics.SIM_RESET, topics.MOVE))
    return str(refused.value)


@pytest.mark.parametrize(("name", "value", "named"), [
    ("fixed_elevation_deg", 30.0, "fixed_elevation_deg 30.0 (planner: 20.0)"),
    ("motion_sigma_deg", [2.0], "motion_sigma_deg [2.0] (planner: [1.0])"),
])
def test_a_simulator_with_another_scenarios_setting_is_refused(cups, ros_context, name, value, named):
    from avr_sim.sim_node import SimulatorNode

    _, parts = cups
    assert parts.simulator_settings[name] != value
    settings = dict(parts.simulator_settings, **{name: value})
    sim = SimulatorNode(context=ros_context, parameter_overrides=[Parameter(k, value=v) for k, v in settings.items()])
    text = _refused(parts, ros_context, [sim])
    assert "simulator (fingerprint " in text and named in text, text
    assert "no episode started" in text and "--ros-args --params-file" in text and "cups.yaml" in text
    assert "-p fixed_elevation_deg:=20.0" in text  # the simulator's own arguments of the scenario


def test_the_simulator_started_on_its_own_with_its_defaults_is_refused(cups, ros_context):
    """The README's way: ``simulator`` with its defaults (elevation 30 deg, motion noise 2 deg) beside cups nodes
    (20 and 1): refused, naming both settings; the simulator's ready line shows what it runs with."""
    pipe, parts = cups
    env, exe = installed("avr_sim", "simulator", AVR_CACHE_DIR=str(pipe.cache_dir))
    sim = subprocess.Popen([str(exe)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        text = _refused(parts, ros_context)
    finally:
        sim.terminate()
        try:
            _, err = sim.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            sim.kill()
            _, err = sim.communicate()
    assert "fixed_elevation_deg 30.0 (planner: 20.0)" in text and "motion_sigma_deg [2.0] (planner: [1.0])" in text
    ready = [line for line in err.splitlines() if "simulator ready: no scenario (render settings)" in line]
    assert len(ready) == 1 and '"fixed_elevation_deg": 30.0' in ready[0], err
    assert "Traceback" not in err, err
