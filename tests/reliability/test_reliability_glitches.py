"""Case 5 of issue 20 (one glitch does not end the run): an unreadable episode start or reset mid-episode is
reported (with no stamp: it belongs to no step) and the episode goes on to the same decision as without."""
from __future__ import annotations

import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import Header, String

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.nodes.planner import PlannerNode, make_graph_nodes
from avr_nodes.nodes.termination import TerminationNode
from support.nodes_harness import FakeSimulator, spinning, synthetic_components

pytestmark = pytest.mark.ros


class Glitches:
    """An observer that, at every view, sends an unreadable episode start and the simulator's answer to an
    unreadable reset (an error on avr/sim/status without a stamp, as the simulator node sends it)."""

    def __init__(self, node):
        self.episode = topics.create_publisher(node, topics.EPISODE)
        self.status = topics.create_publisher(node, topics.SIM_STATUS)
        self.sent = 0

    def started(self, episode):
        pass

    def stepped(self, episode, step):
        self.episode.publish(String(data="{not json"))
        self.status.publish(cv.Status("error", "refused reset (stamp 0): unreadable reset request: data: ...",
                                      Header(), {"request": "reset"}).to_msg())
        self.sent += 1


def test_an_unreadable_episode_start_or_reset_mid_episode_does_not_end_it(ros_context_factory):
    import rclpy

    results = {}
    for glitchy in (False, True):
        ctx = ros_context_factory()
        parts = synthetic_components()
        nodes = make_graph_nodes(parts, ctx, "random", simulator_factory=FakeSimulator)
        planner = PlannerNode(parts, context=ctx, parameter_overrides=[Parameter("step_timeout", value=10.0)])
        probe = rclpy.create_node("glitch_probe", context=ctx)
        with spinning(ctx, [*nodes, planner, probe]):
            planner.wait_for_graph()
            observer = Glitches(probe) if glitchy else None  # after the start-up: it publishes on avr/episode
            results[glitchy] = [planner.run_episode(i, s, observer=observer) for i, s in enumerate((4, 5))]
        if glitchy:
            assert observer.sent >= 2
            assert all(n.dropped["refused"] >= 1 for n in nodes if isinstance(n, TerminationNode))
    for clean, glitched in zip(results[False], results[True]):
        assert glitched.decision is not None and glitched.decision.views == clean.decision.views
        assert glitched.decision.class_name == clean.decision.class_name
        np.testing.assert_allclose([s.certainty for s in glitched.steps], [s.certainty for s in clean.steps])


def test_a_real_image_in_a_flood_of_5000_bad_ones_gets_its_features(ros_context):
    import rclpy

    from avr_interfaces import frames
    from avr_nodes.nodes.feature_extractor import FeatureExtractorNode
    from support.nodes_harness import CLASSES, render
    from support.reliability_harness import START, bench, header

    with bench(ros_context, FeatureExtractorNode(synthetic_components(), context=ros_context), (topics.IMAGE,),
               (topics.FEATURES,)) as b:
        sim = rclpy.create_node("simulator_stand_in", context=ros_context)  # the real image's own publisher
        pub = topics.create_publisher(sim, topics.IMAGE)
        assert b.spin_until(lambda: pub.get_subscription_count() >= 1)
        good = cv.image_to_msg(render(CLASSES[0], np.array([0.0])), header(START, frames.CAMERA_OPTICAL))
        bad = cv.image_to_msg(np.zeros((12, 20), np.uint8), header(START + 1, frames.CAMERA_OPTICAL))  # wrong size
        for _ in range(2500):
            b.probe.publish(topics.IMAGE, bad)
        pub.publish(good)
        for _ in range(2500):
            b.probe.publish(topics.IMAGE, bad)
        got = b.spin_until(lambda: START in b.probe.stamps(topics.FEATURES), timeout=30)
        sim.destroy_node()
        assert got, f"the real image was lost in the flood (the node saw {dict(b.node.dropped)})"
