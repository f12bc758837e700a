"""A recognition node started on its own (its own process) with other settings: one "ready" line with its
scenario and settings; the planner refuses it, and it refuses the planner's episode start on avr/errors."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rclpy.parameter import Parameter

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.nodes.planner import PlannerNode, StepError, make_graph_nodes
from support.nodes_harness import FakeSimulator, spinning, synthetic_components
from support.reliability_harness import Probe, header
from support.ros import TEST_DOMAIN_ID

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]

TERMINATION = """
from avr_nodes.nodes.common import run_single
from avr_nodes.nodes.termination import TerminationNode
from support.nodes_harness import synthetic_components

parts = synthetic_components(t_max=4)

def termination():
    return TerminationNode(parts)

run_single(termination)
"""


def test_a_node_of_other_settings_in_its_own_process_is_refused_and_refuses(ros_context):
    env = dict(os.environ, ROS_DOMAIN_ID=str(TEST_DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONPATH=os.pathsep.join(str(ROOT / p) for p in ("avr_interfaces", "avr_nodes", "sim", "tests")))
    node = subprocess.Popen([sys.executable, "-c", TERMINATION], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    parts = synthetic_components()  # t_max 5
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=FakeSimulator)
    ours = next(n for n in nodes if n.get_name() == "termination")  # the other process's takes its place
    nodes.remove(ours)
    ours.destroy_node()
    planner = PlannerNode(parts, context=ros_context, parameter_overrides=[Parameter("startup_timeout", value=60.0)])
    probe = Probe(ros_context, watched=(topics.ERRORS, topics.TERMINATION, topics.DECISION))
    try:
        with spinning(ros_context, [*nodes, planner, probe.node]):
            with pytest.raises(StepError, match=r"\n  termination: t_max: ours 5 / theirs 4\n"
                                                r"(.*\n)*fix: restart termination on the planner's scenario"):
                planner.wait_for_graph()
            # the planner's episode start, sent anyway: the node refuses it on avr/errors
            pub = probe.publisher(topics.EPISODE)
            deadline = time.monotonic() + 30
            while planner.count_subscribers(topics.ERRORS.name) < 1 or pub.get_subscription_count() < 4:
                assert time.monotonic() < deadline, "the probe's episode start does not reach the node"
                time.sleep(0.05)
            start = time.time_ns()
            pub.publish(cv.EpisodeStart(0, 0, "recognize", header(start), "cups",
                                        planner.graph_check.fingerprints).to_msg())
            while not any(cv.stamp_to_ns(e.header) == start for e in probe.errors()):
                assert time.monotonic() < deadline + 30, "no refusal on avr/errors"
                time.sleep(0.05)
    finally:
        node.terminate()
        try:
            _, err = node.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            node.kill()
            _, err = node.communicate()
    refusal = next(e for e in probe.errors() if cv.stamp_to_ns(e.header) == start)
    assert refusal.node == "termination" and refusal.message.startswith("refusing episode 0")
    assert planner.graph_check.fingerprints["termination"] in refusal.message
    assert not probe.got[topics.TERMINATION.name] and not probe.got[topics.DECISION.name]
    ready = [line for line in err.splitlines() if "termination ready: scenario 'cups'" in line]
    assert len(ready) == 1 and '"t_max": 4' in ready[0], err
    assert "Traceback" not in err, err
