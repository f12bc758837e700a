"""Case 2 of issue 20 (stale requests): a valid reset, move or episode start stamped before the current episode
(or before the last executed request), sent again mid-episode, is refused naming the topic and the stamp and
is not carried out; the running episode goes on."""
from __future__ import annotations

import numpy as np
import pytest
from rclpy.parameter import Parameter

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.nodes.termination import TerminationNode
from avr_sim.sim_node import SimulatorNode
from support.nodes_harness import CLASSES, SPACE, synthetic_components
from support.reliability_harness import (
    START,
    ask_for,
    belief_cloud,
    bench,
    episode_msg,
    header,
    uniform_belief,
)

pytestmark = pytest.mark.ros

SIM_PARAMS = {"width": 16, "height": 16, "dims": 2, "motion_sigma_deg": [0.0]}


@pytest.fixture
def sim(ros_context, tmp_path):
    params = {**SIM_PARAMS, "cache_dir": str(tmp_path)}
    node = SimulatorNode(context=ros_context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    with bench(ros_context, node, (topics.SIM_RESET, topics.MOVE), (topics.IMAGE, topics.SIM_STATUS)) as b:
        yield b


def _reset(stamp, obj, pose):
    return cv.ResetRequest(obj, np.asarray(pose, float), 1, header(stamp)).to_msg()


def _poses(b):
    return {cv.stamp_of(m): cv.pose_msg_to_viewpoint(m, 2) for m in b.probe.got[topics.CAMERA_POSE.name]}


def test_the_simulator_refuses_a_stale_reset_and_move_and_the_episode_goes_on(sim):
    b, pr = sim, sim.probe
    first = b.node.sim.class_names[0]
    pr.publish(topics.SIM_RESET, _reset(START, first, (30.0, 40.0)))
    assert b.spin_until(lambda: START in pr.stamps(topics.IMAGE))
    pr.publish(topics.MOVE, cv.move_to_msg([10.0, 0.0], header(START + 2)))
    assert b.spin_until(lambda: START + 2 in pr.stamps(topics.IMAGE) and START + 2 in _poses(b))
    other = b.node.sim.class_names[1]
    stale = [(topics.SIM_RESET, _reset(START - 500, other, (200.0, 70.0))),  # before the episode start
             (topics.MOVE, cv.move_to_msg([90.0, 0.0], header(START + 1))),  # before the last executed move
             (topics.SIM_RESET, _reset(START + 2, other, (200.0, 70.0)))]  # the open step's stamp, another kind
    for i, (t, msg) in enumerate(stale):  # avr/sim/status is latched keep-last 1: one at a time
        pr.publish(t, msg)
        assert b.spin_until(lambda n=i + 1: len([s for s in pr.status() if s.level == "error"]) == n)
    errors = [s for s in pr.status() if s.level == "error"]
    for err, (t, _), stamp in zip(errors, stale, (START - 500, START + 1, START + 2)):
        assert cv.stamp_to_ns(err.header) == stamp and err.extra.get("stale") is True
        assert f"'{t.name}'" in err.message and f"stamp {stamp}" in err.message and "episode goes on" in err.message
    pr.publish(topics.MOVE, cv.move_to_msg([10.0, 0.0], header(START + 3)))
    assert b.spin_until(lambda: START + 3 in _poses(b))
    assert sorted(pr.stamps(topics.IMAGE)) == [START, START + 2, START + 3]  # the stale ones were not executed
    np.testing.assert_allclose(_poses(b)[START + 3], [50.0, 40.0], atol=0.2)  # from the episode's own state
    assert b.node.dropped["stale reset"] == 2 and b.node.dropped["stale move"] == 1


def test_a_stale_episode_start_keeps_the_running_episode(ros_context):
    with bench(ros_context, TerminationNode(synthetic_components(), context=ros_context),
               (topics.EPISODE, topics.MOVE, topics.BELIEF), (topics.TERMINATION, topics.ERRORS)) as b:
        p = b.probe
        p.publish(topics.EPISODE, episode_msg(START))
        p.publish(topics.BELIEF, belief_cloud(uniform_belief(CLASSES, SPACE), START))
        assert b.spin_until(lambda: START in p.stamps(topics.TERMINATION))
        p.publish(topics.EPISODE, episode_msg(START - 500, episode=7))  # an old episode start, sent again
        assert b.spin_until(lambda: p.error_for(START - 500) is not None)
        err = p.error_for(START - 500).message
        assert "stale episode start" in err and f"'{topics.EPISODE.name}'" in err and f"stamp {START - 500}" in err
        ask_for(b, [START + 1])
        p.publish(topics.BELIEF, belief_cloud(uniform_belief(CLASSES, SPACE), START + 1))
        assert b.spin_until(lambda: START + 1 in p.stamps(topics.TERMINATION))
        verdict = cv.Verdict.from_msg(p.got[topics.TERMINATION.name][-1])
        assert verdict.t == 2  # the running episode went on: its second view
        assert b.node.dropped["stale"] == 1
