"""The simulator with another scenario's settings beside cups nodes: the planner refuses with a message naming
the setting, and no episode starts, no decision is published (avr_sim's simulator node, cups pipeline); started on
its own with its defaults it runs the default scenario's settings."""
from __future__ import annotations

import json
import select
import subprocess
import time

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
    ("fixed_elevation_deg", 30.0, "fixed_elevation_deg: ours 20.0 / theirs 30.0"),
    ("motion_sigma_deg", [2.0], "motion_sigma_deg: ours [1.0] / theirs [2.0]"),
])
def test_a_simulator_with_another_scenarios_setting_is_refused(cups, ros_context, name, value, named):
    from avr_sim.sim_node import SimulatorNode

    _, parts = cups
    assert parts.simulator_settings[name] != value
    settings = dict(parts.simulator_settings, **{name: value})
    sim = SimulatorNode(context=ros_context, parameter_overrides=[Parameter(k, value=v) for k, v in settings.items()])
    text = _refused(parts, ros_context, [sim])
    assert f"\n  simulator: {named}\n" in text and "no episode started" in text, text
    fix = text.splitlines()[-1]  # the one command: the simulator restarted with the scenario's own arguments
    assert fix.startswith("fix: restart simulator on the planner's scenario 'cups': `ros2 run avr_sim simulator "
                          "--ros-args -p "), fix
    assert "-p fixed_elevation_deg:=20.0" in fix and "-p motion_sigma_deg:=[1.0]" in fix, fix


def test_the_simulator_started_on_its_own_runs_the_default_scenarios_settings(cups):
    """The README's way, ``simulator`` with its defaults: its defaults are the scenario's (one default per setting,
    tests/nodes/test_node_parameters.py), so the settings of its ready line are the cups scenario's (elevation 20
    deg, motion noise 1 deg): what the planner compares, beside cups nodes it is not refused."""
    pipe, parts = cups
    env, exe = installed("avr_sim", "simulator", AVR_CACHE_DIR=str(pipe.cache_dir))
    sim = subprocess.Popen([str(exe)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    assert sim.stderr is not None
    ready, seen = None, []
    try:
        deadline = time.monotonic() + 120.0  # a guard against a hung start, not a measurement
        while ready is None and sim.poll() is None and time.monotonic() < deadline:
            if select.select([sim.stderr], [], [], 1.0)[0]:
                seen.append(sim.stderr.readline())
                if "simulator ready: no scenario (render settings)" in seen[-1]:
                    ready = seen[-1]
    finally:
        sim.terminate()
        try:
            _, err = sim.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            sim.kill()
            _, err = sim.communicate()
    text = "".join(seen) + err
    assert ready is not None, text
    settings = json.loads(ready.split(", settings ", 1)[1])
    assert {k: settings[k] for k in parts.simulator_settings} == parts.simulator_settings, ready
    assert settings["fixed_elevation_deg"] == 20.0 and settings["motion_sigma_deg"] == [1.0], ready
    assert "Traceback" not in text, text
