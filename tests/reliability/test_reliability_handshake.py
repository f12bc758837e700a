"""Case 4 of issue 20 (start-up by handshake): the planner knows its peers by the node names they announce and
waits until their subscriptions to its request topics are matched (its own recorder, a viewer, a probe never
stand in for a peer); a second planner on the same domain is refused, naming it."""
from __future__ import annotations

import pytest
from rclpy.parameter import Parameter

from avr_interfaces import topics
from avr_nodes.nodes.planner import PlannerNode, StepError, make_graph_nodes
from avr_nodes.nodes.termination import TerminationNode
from support.nodes_harness import FakeSimulator, spinning, synthetic_components

pytestmark = pytest.mark.ros


def _planner(parts, ctx):
    return PlannerNode(parts, context=ctx, parameter_overrides=[Parameter("step_timeout", value=10.0)])


def test_a_peer_whose_subscription_is_not_matched_is_waited_for_not_replaced_by_the_recorder(ros_context):
    import rclpy

    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=FakeSimulator)
    termination = next(n for n in nodes if isinstance(n, TerminationNode))
    termination.destroy_subscription(termination.sub_episode)  # announced and running, but not (yet) subscribed
    recorder = rclpy.create_node("avr_recorder", context=ros_context)  # hears everything: one more subscriber
    recorder_subs = [topics.create_subscription(recorder, t, lambda m: None)
                     for t in (topics.EPISODE, topics.MOVE, topics.SIM_RESET)]
    planner = _planner(parts, ros_context)
    with spinning(ros_context, [*nodes, recorder, planner]):
        with pytest.raises(StepError, match=r"termination \(termination\) is not subscribed to 'avr/episode'"):
            planner.wait_for_graph(timeout=2.0)
        termination.sub_episode = topics.create_subscription(termination, topics.EPISODE, termination.on_episode)
        planner.wait_for_graph(timeout=10.0)  # matched now: the handshake completes
        assert planner.run_episode(0, 4).decision is not None
    assert recorder_subs


def test_a_second_planner_on_the_domain_is_refused_naming_it(ros_context):
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=FakeSimulator)
    first = _planner(parts, ros_context)
    with spinning(ros_context, [*nodes, first]) as ex:
        first.wait_for_graph()
        second = _planner(parts, ros_context)
        ex.add_node(second)
        with pytest.raises(StepError, match=r"another planner runs on ROS_DOMAIN_ID=\d+: /planner"):
            second.wait_for_graph(timeout=5.0)
        assert first.run_episode(0, 4).decision is not None  # the refused one published nothing
