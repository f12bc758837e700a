"""The viewpoint_policy node plans within the reachable views: it keeps the avr/allowed_moves of each capture by
stamp, proposes only moves of the belief's set, holds a belief whose set has not arrived and reports a set that
never comes on avr/errors. Own rclpy.Context per test, the synthetic scenario of support.nodes_harness."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import String

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.core.views import MoveSet, ViewLimits
from avr_nodes.nodes.viewpoint_policy import ViewpointPolicyNode
from support.nodes_harness import CLASSES, SPACE, synthetic_components
from support.reliability_harness import START, belief_cloud, bench, episode_msg, header, uniform_belief

pytestmark = pytest.mark.ros

SECTOR = ViewLimits(((0.0, 90.0),))


def allowed_msg(moves: MoveSet, stamp: int):
    return cv.AllowedMoves.from_dict(moves.to_dict(), header(stamp)).to_msg()


def make(ctx, policy: str, limited: bool = True, timeout_s: float = 5.0) -> ViewpointPolicyNode:
    parts = synthetic_components()
    if limited:
        parts = dataclasses.replace(parts, view_limits=SECTOR)
    return ViewpointPolicyNode(parts, context=ctx, parameter_overrides=[
        Parameter("policy", value=policy), Parameter("allowed_moves_timeout_s", value=timeout_s)])


def moves_of(b) -> dict[int, np.ndarray]:
    return {cv.stamp_of(m): cv.msg_to_move(m, SPACE.dims) for m in b.probe.got[topics.NEXT_MOVE.name]}


@pytest.mark.parametrize("policy", ["random", "info_gain"])
def test_the_policy_node_moves_stay_in_the_set_of_each_belief(ros_context, policy):
    node = make(ros_context, policy)
    with bench(ros_context, node, (topics.EPISODE, topics.ALLOWED_MOVES, topics.BELIEF),
               (topics.NEXT_MOVE, topics.ERRORS)) as b:
        p = b.probe
        p.publish(topics.EPISODE, episode_msg(START, seed=2))
        belief = uniform_belief(CLASSES, SPACE)
        rng = np.random.default_rng(0)
        sets = {}
        for i in range(6):
            stamp = START + i
            view = SECTOR.sample(rng, 1, SPACE)[0]  # the capture's cell view, in the sector
            sets[stamp] = SECTOR.moves_from(view, SPACE)
            p.publish(topics.ALLOWED_MOVES, allowed_msg(sets[stamp], stamp))
            assert b.spin_until(lambda s=stamp: s in node.allowed)
            p.publish(topics.BELIEF, belief_cloud(belief, stamp))
            assert b.spin_until(lambda s=stamp: s in moves_of(b))
        got = moves_of(b)
        for stamp, moves in sets.items():
            assert bool(moves.contains(got[stamp])[0]), (stamp, moves, got[stamp])
        assert not p.errors()


def test_a_belief_waits_for_its_set_and_a_missing_set_is_reported(ros_context):
    node = make(ros_context, "random", timeout_s=2.0)  # time for the set to arrive on a loaded machine
    with bench(ros_context, node, (topics.EPISODE, topics.ALLOWED_MOVES, topics.BELIEF),
               (topics.NEXT_MOVE, topics.ERRORS)) as b:
        p = b.probe
        p.publish(topics.EPISODE, episode_msg(START, seed=1))
        belief = uniform_belief(CLASSES, SPACE)
        narrow = MoveSet(((20.0, 25.0),))
        p.publish(topics.BELIEF, belief_cloud(belief, START))  # its set comes after it
        assert b.spin_until(lambda: START in node.held)
        assert START not in moves_of(b)
        p.publish(topics.ALLOWED_MOVES, allowed_msg(narrow, START))
        assert b.spin_until(lambda: START in moves_of(b))
        assert bool(narrow.contains(moves_of(b)[START])[0]) and not node.held
        p.publish(topics.BELIEF, belief_cloud(belief, START + 1))  # no set ever
        assert b.spin_until(lambda: p.error_for(START + 1) is not None)
        err = p.error_for(START + 1)
        assert err.node == "viewpoint_policy" and "avr/allowed_moves" in err.message, err.message
        assert START + 1 not in moves_of(b) and node.dropped["no_allowed_moves"] == 1


def test_unlimited_views_answer_at_once_and_still_use_a_set_that_comes(ros_context):
    node = make(ros_context, "random", limited=False)
    with bench(ros_context, node, (topics.EPISODE, topics.ALLOWED_MOVES, topics.BELIEF),
               (topics.NEXT_MOVE, topics.ERRORS)) as b:
        p = b.probe
        p.publish(topics.EPISODE, episode_msg(START, seed=1))
        belief = uniform_belief(CLASSES, SPACE)
        p.publish(topics.BELIEF, belief_cloud(belief, START))
        assert b.spin_until(lambda: START in moves_of(b))  # no set, no limits: today's answer
        narrow = MoveSet(((-5.0, 5.0),))
        p.publish(topics.ALLOWED_MOVES, allowed_msg(narrow, START + 1))
        assert b.spin_until(lambda: START + 1 in node.allowed)
        p.publish(topics.BELIEF, belief_cloud(belief, START + 1))
        assert b.spin_until(lambda: START + 1 in moves_of(b))
        assert bool(narrow.contains(moves_of(b)[START + 1])[0])
        p.publish(topics.ALLOWED_MOVES, String(data='{"header": {"stamp": {"sec": 0, "nanosec": 5}}, '
                                                    '"azimuth_deg": [[10, 0]]}'))
        assert b.spin_until(lambda: any("azimuth_deg" in e.message for e in p.errors()))
