"""Errors that send the user the wrong way (issue 32, item 11): each timeout and refusal of the
planner names the actual cause.

- a silent topic's timeout says whether its producer is gone (nobody publishes the topic) or there
  but not answering (stopped, stuck): two faults with different remedies, before both were "is the
  node running?";
- an episode start nobody acknowledged names every subscriber of ``avr/episode``, and a foreign one
  (here a stopped process) as the likely cause, instead of "belief_fusion, viewpoint_policy and
  termination";
- an error report for the step from a node outside the graph, in termination's name, says it may
  be forged;
- a flood: ``test_reliability_floods.py``."""
from __future__ import annotations

import os
import signal
import time

import outsider
import pytest
import rclpy
from rclpy.parameter import Parameter

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.nodes.planner import PlannerNode, StepError, make_graph_nodes
from avr_nodes.nodes.termination import TerminationNode
from support.nodes_harness import FakeSimulator, spinning, synthetic_components

pytestmark = pytest.mark.ros


def _planner(parts, ctx, timeout: float = 3.0):
    return PlannerNode(parts, context=ctx,
                       parameter_overrides=[Parameter("step_timeout", value=timeout)])


class StuckTermination(TerminationNode):
    """Takes every belief and answers none (a node that is there but stuck)."""

    def on_belief(self, msg):
        return None


def _subscribers(node, name: str) -> set[str]:
    return {i.node_name for i in node.get_subscriptions_info_by_topic(name)}


def _until(condition, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.02)
    return bool(condition())


def _with_stuck_termination(parts, ctx):
    nodes = make_graph_nodes(parts, ctx, "random", simulator_factory=FakeSimulator)
    for n in [n for n in nodes if isinstance(n, TerminationNode)]:
        nodes.remove(n)
        n.destroy_node()
    return [*nodes, StuckTermination(parts, context=ctx)]


def test_a_stuck_producer_and_a_gone_one_are_told_apart(ros_context):
    parts = synthetic_components()
    nodes = _with_stuck_termination(parts, ros_context)
    stuck = nodes[-1]
    planner = _planner(parts, ros_context)
    with spinning(ros_context, [*nodes, planner]) as ex:
        planner.wait_for_graph()
        with pytest.raises(StepError, match=r"no message on 'avr/termination' .*: 1 publisher\(s\) "
                                            r"of it are in the graph \(termination\): it is there "
                                            r"but did not answer this step"):
            planner.run_episode(0, 1)
        ex.remove_node(stuck)
        stuck.destroy_node()  # now it is gone
        with pytest.raises(StepError, match=r"no message on 'avr/termination' .*: nobody publishes "
                                            r"it now: the node has gone .*is the termination node "
                                            r"running"):
            planner.run_episode(1, 2)


def test_an_unacknowledged_episode_start_names_the_stopped_foreign_subscriber(ros_context_factory):
    domain = outsider.domain(89)
    ctx = ros_context_factory(domain)
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ctx, "random", simulator_factory=FakeSimulator)
    planner = _planner(parts, ctx, timeout=2.0)
    with spinning(ctx, [*nodes, planner]):
        spec = {"node": "hostile", "subscribe": [topics.EPISODE.name], "stay": True}
        hostile = outsider.spawn(spec, domain)
        try:
            assert outsider.wait_sent(hostile) == 0
            assert _until(lambda: "hostile" in _subscribers(planner, topics.EPISODE.name))
            planner.wait_for_graph()
            # its reader acknowledges while it runs
            assert planner.run_episode(0, 1).decision is not None
            os.kill(hostile.pid, signal.SIGSTOP)
            with pytest.raises(StepError) as refused:
                planner.run_episode(1, 2)
        finally:
            os.kill(hostile.pid, signal.SIGCONT)
            outsider.leave(hostile)
    text = str(refused.value)
    assert "was not acknowledged by every subscriber within 2 s" in text, text
    assert ("its subscribers now: belief_fusion, feature_extractor, termination, viewpoint_policy, "
            "and 1 not of the graph (hostile): a reliable subscriber that stopped") in text, text


def test_an_error_in_terminations_name_from_outside_the_graph_may_be_forged(ros_context):
    parts = synthetic_components()
    # the step waits: the forged error comes first
    nodes = _with_stuck_termination(parts, ros_context)
    planner = _planner(parts, ros_context, timeout=10.0)
    hostile = rclpy.create_node("hostile", context=ros_context)
    forge = topics.create_publisher(hostile, topics.ERRORS)

    def on_reset(msg):  # the running step's stamp (its first capture), in termination's name
        header = cv.ResetRequest.from_msg(msg).header
        forge.publish(cv.NodeError("termination", "cannot check the belief", header).to_msg())

    topics.create_subscription(hostile, topics.SIM_RESET, on_reset)
    with spinning(ros_context, [*nodes, planner, hostile]):
        planner.wait_for_graph()
        with pytest.raises(StepError, match=r"view 1 \(stamp \d+\): termination: cannot check the "
                                            r"belief \(reported on 'avr/errors', which 1 node\(s\) "
                                            r"outside the graph publish too: hostile; the report "
                                            r"may be forged"):
            planner.run_episode(0, 1)
