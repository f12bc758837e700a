"""Stamps from the future (issue 32, item 2): an episode start and a reset stamped at the largest time a stamp
carries, sent once from another process, are refused and reported (more than ``future_margin_s`` ahead of the
node's clock); one a little ahead is taken but counts as the moment it came, so the planner that owns the run,
and a fresh planner after it, are never shut out."""
from __future__ import annotations

import time

import numpy as np
import outsider
import pytest
from rclpy.parameter import Parameter

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.nodes.base import RecognitionNode
from avr_nodes.nodes.common import StampWindow
from avr_nodes.nodes.planner import PlannerNode, make_graph_nodes
from support.nodes_harness import FakeSimulator, spinning, synthetic_components
from support.reliability_harness import Probe

pytestmark = pytest.mark.ros

#: the largest time a builtin_interfaces/Time carries (int32 seconds)
FAR = (2**31 - 1) * cv.NS_PER_S + 999_999_999


def _until(condition, timeout: float = 10.0) -> bool:
    """Wait (the graph spins on a background thread) until ``condition()`` holds or ``timeout`` passes."""
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.02)
    return bool(condition())


def _planner(parts, ctx):
    return PlannerNode(parts, context=ctx, parameter_overrides=[Parameter("step_timeout", value=10.0)])


def _episode(stamp: int, episode: int = 0) -> dict:
    return {"topic": topics.EPISODE.name,
            "data": cv.EpisodeStart(episode, 3, "recognize", cv.make_header(stamp), "", {}).to_msg().data}


def _reset(stamp: int) -> dict:
    return {"topic": topics.SIM_RESET.name,
            "data": cv.ResetRequest("stripes_a", np.array([10.0]), 1, cv.make_header(stamp)).to_msg().data}


def test_an_episode_start_from_the_far_future_is_refused_and_locks_nobody_out(ros_context_factory):
    domain = outsider.domain(54)
    ros_context = ros_context_factory(domain)
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=FakeSimulator)
    recognition = [n for n in nodes if isinstance(n, RecognitionNode)]
    planner = _planner(parts, ros_context)
    probe = Probe(ros_context, watched=(topics.ERRORS,))
    with spinning(ros_context, [*nodes, planner, probe.node]) as ex:
        planner.wait_for_graph()
        assert planner.run_episode(0, 1).decision is not None
        hostile = outsider.spawn({"node": "hostile", "wait_for": {topics.EPISODE.name: 4, topics.SIM_RESET.name: 1},
                                  "messages": [_episode(FAR, 9), _reset(FAR)]}, domain)
        assert outsider.wait_sent(hostile) == 2
        outsider.leave(hostile)
        assert _until(lambda: len([e for e in probe.errors() if cv.stamp_to_ns(e.header) == FAR]) == 4)  # each node
        for e in probe.errors():
            assert f"'{topics.EPISODE.name}'" in e.message and "ahead of this node's clock" in e.message, e.message
            assert "future_margin_s" in e.message
        assert all(n.dropped["future"] == 1 for n in recognition)
        for episode in (1, 2):  # the owner's next episodes are taken: the far stamp never became the newest
            assert planner.run_episode(episode, episode).decision is not None
        ex.remove_node(planner)
        planner.destroy_node()
        fresh = _planner(parts, ros_context)  # and a fresh planner started afterwards
        ex.add_node(fresh)
        fresh.wait_for_graph()
        assert fresh.run_episode(3, 3).decision is not None


def test_a_start_a_little_ahead_is_taken_but_the_owners_next_one_is_newer(ros_context_factory):
    domain = outsider.domain(57)
    ros_context = ros_context_factory(domain)
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=FakeSimulator)
    recognition = [n for n in nodes if isinstance(n, RecognitionNode)]
    planner = _planner(parts, ros_context)
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph()
        ahead = planner.get_clock().now().nanoseconds + 4 * cv.NS_PER_S  # within the default margin of 5 s
        hostile = outsider.spawn({"node": "hostile", "wait_for": {topics.EPISODE.name: 4},
                                  "messages": [_episode(ahead, 9)]}, domain)
        assert outsider.wait_sent(hostile) == 1  # acknowledged: in every node's queue before the planner's start
        outsider.leave(hostile)
        # the planner's episode start is stamped before `ahead` but after its arrival: newer than what it counts as
        assert planner.run_episode(0, 1).decision is not None
        assert all(n.dropped["future"] == 0 and n.dropped["stale"] == 0 for n in recognition)  # taken, not refused


def test_the_margin_is_a_parameter_of_every_recognition_node(ros_context):
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=FakeSimulator)
    try:
        for n in nodes:
            if isinstance(n, RecognitionNode):
                assert n.params["future_margin_s"] == 5.0 and n.window.margin_s == 5.0
                assert n.window.refusal("avr/episode", n.window.now_ns() + 6 * cv.NS_PER_S) is not None
                assert n.window.refusal("avr/episode", n.window.now_ns() + 4 * cv.NS_PER_S) is None
    finally:
        for n in nodes:
            n.destroy_node()
    stopped = StampWindow(lambda: 0)  # simulated time before its first message: no clock to compare with
    assert stopped.refusal("avr/episode", FAR) is None and stopped.settled(FAR) == FAR


@pytest.mark.sim
def test_a_reset_from_the_far_future_does_not_lock_the_simulator(ros_context_factory, tmp_path):
    domain = outsider.domain(56)
    ros_context = ros_context_factory(domain)
    pytest.importorskip("pybullet")
    from avr_sim.sim_node import SimulatorNode
    from support.reliability_harness import bench

    params = {"width": 16, "height": 16, "dims": 1, "cache_dir": str(tmp_path)}
    node = SimulatorNode(context=ros_context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    with bench(ros_context, node, (topics.SIM_RESET,), (topics.IMAGE, topics.SIM_STATUS)) as b:
        hostile = outsider.spawn({"node": "hostile", "wait_for": {topics.SIM_RESET.name: 1},
                                  "messages": [{**_reset(FAR), "data": cv.ResetRequest(
                                      node.sim.class_names[0], np.array([10.0]), 1, cv.make_header(FAR)).to_msg().data}]},
                                 domain)
        assert outsider.wait_sent(hostile) == 1
        outsider.leave(hostile)
        now = node.get_clock().now().nanoseconds
        b.probe.publish(topics.SIM_RESET, cv.ResetRequest(node.sim.class_names[0], np.array([20.0]), 1,
                                                          cv.make_header(now)).to_msg())
        assert b.spin_until(lambda: now in b.probe.stamps(topics.IMAGE), timeout=5.0)
        assert FAR not in b.probe.stamps(topics.IMAGE)
