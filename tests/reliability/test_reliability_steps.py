"""Reliability of the lock-step protocol: duplicate, stale, orphan and missing messages; stalled topics.

Own rclpy.Context per test; the synthetic scenario and stand-in simulator of support.nodes_harness. The
planner never hangs: a missing answer ends the step after ``step_timeout`` with an error naming the
silent topic and the node that should have published it.
"""
from __future__ import annotations

import time

import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import String

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.core.termination import Termination
from avr_nodes.nodes.belief_fusion import BeliefFusionNode
from avr_nodes.nodes.planner import PlannerNode, StepError, make_graph_nodes
from avr_nodes.nodes.viewpoint_policy import ViewpointPolicyNode
from support.nodes_harness import CLASSES, FakeSimulator, spinning, synthetic_components
from support.reliability_harness import START, bench, dropped, episode_msg, features_msg, move_msg

pytestmark = pytest.mark.ros


def _planner(parts, ctx, **params):
    return PlannerNode(parts, context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def _never_done(parts):
    """Episodes that run to T_max (threshold 1.0): a fault mid-episode is always reached."""
    parts.termination = Termination(1.0, parts.termination.t_max, len(CLASSES))
    return parts


# --------------------------------------------------------------------------------------------- whole graph
class NoisySimulator(FakeSimulator):
    """Answers every request twice, adds an image with a stamp nobody asked for (one below the request's) and an
    error report for that stray stamp."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.pub_errors = topics.create_publisher(self, topics.ERRORS)

    def _answer(self, image, header):
        super()._answer(image, header)
        super()._answer(image, header)  # a duplicate capture
        stale = cv.make_header(cv.stamp_to_ns(header) - 1, header.frame_id)
        self.pub_image.publish(cv.image_to_msg(np.zeros_like(image), stale))  # out of order, no move before it
        self.pub_errors.publish(cv.NodeError("somebody", "an error about another capture", stale).to_msg())


def test_duplicate_and_stray_captures_change_no_decision(ros_context_factory):
    """Same seeds with and without duplicate / stray images (and errors about the stray stamps): the same moves,
    views and decisions."""
    seeds = (4, 5)
    results = {}
    for sim in (FakeSimulator, NoisySimulator):
        ctx = ros_context_factory()
        parts = synthetic_components()
        nodes = make_graph_nodes(parts, ctx, "random", simulator_factory=sim)
        planner = _planner(parts, ctx, step_timeout=10.0)
        with spinning(ctx, [*nodes, planner]):
            planner.wait_for_graph()
            results[sim.__name__] = [planner.run_episode(i, s) for i, s in enumerate(seeds)]
        if sim is NoisySimulator:
            assert planner.dropped["duplicate"] > 0
    for clean, noisy in zip(results["FakeSimulator"], results["NoisySimulator"]):
        assert len(noisy.steps) == len(clean.steps)
        np.testing.assert_allclose(np.array(noisy.moves), np.array(clean.moves), atol=1e-12)
        np.testing.assert_allclose([s.certainty for s in noisy.steps], [s.certainty for s in clean.steps], atol=1e-12)
        assert noisy.decision.class_name == clean.decision.class_name
        assert noisy.decision.views == clean.decision.views


class DeafSimulator(FakeSimulator):
    """Answers the reset request, never a move."""

    def on_move(self, msg):
        pass


def test_a_move_without_an_image_times_out_naming_the_simulator(ros_context):
    parts = _never_done(synthetic_components())
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=DeafSimulator)
    # view 1's topics must all arrive within the timeout for view 2's missing image to be named: 5 s, not 1 s (as in
    # the stalled-topic test below; the timeout only bounds the wait for an image that never comes)
    planner = _planner(parts, ros_context, step_timeout=5.0)
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph()
        began = time.monotonic()
        with pytest.raises(StepError) as e:
            planner.run_episode(0, 2)
        waited = time.monotonic() - began
    msg = str(e.value)
    assert "view 2" in msg and "no message on 'avr/image'" in msg and "simulator node" in msg, msg
    assert "step_timeout" in msg
    assert waited < 30.0  # it gave up: one step timeout, not a hang


class StallingPolicy(ViewpointPolicyNode):
    """Proposes the first move, then its output topic stalls (while ``stall`` is set)."""

    stall = True

    def on_belief(self, msg):
        if not (self.stall and getattr(self, "_answered", False)):
            self._answered = True
            super().on_belief(msg)


def test_a_stalled_topic_mid_episode_is_named(ros_context):
    from avr_nodes.nodes.belief_fusion import BeliefFusionNode as BF
    from avr_nodes.nodes.feature_extractor import FeatureExtractorNode
    from avr_nodes.nodes.termination import TerminationNode

    parts = _never_done(synthetic_components())
    nodes = [FakeSimulator(context=ros_context), FeatureExtractorNode(parts, context=ros_context),
             BF(parts, context=ros_context), TerminationNode(parts, context=ros_context),
             StallingPolicy(parts, context=ros_context, parameter_overrides=[Parameter("policy", value="random")])]
    # every other topic of view 2 must arrive within the timeout for the stalled one to be named: 5 s, not 1 s (a
    # fresh-clone CI run once had the belief later than 1 s; the timeout only bounds the wait, the stall never ends)
    planner = _planner(parts, ros_context, step_timeout=5.0)
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph()
        with pytest.raises(StepError, match=r"view 2 .*no message on 'avr/next_move'.*viewpoint_policy node"):
            planner.run_episode(0, 1)
        # the graph is not wedged: the planner runs the next episode as soon as the topic answers again
        nodes[-1].stall = False
        res = planner.run_episode(1, 2)
    assert len(res.steps) == parts.termination.t_max


class RogueVerdicts(FakeSimulator):
    """Besides the images, publishes unreadable termination verdicts and one for a class the scenario does not
    have, with every capture's stamp."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.pub_verdict = topics.create_publisher(self, topics.TERMINATION)

    def _answer(self, image, header):
        d = {"header": cv.header_to_dict(header), "done": "maybe"}
        import json

        self.pub_verdict.publish(String(data=json.dumps(d)))
        self.pub_verdict.publish(String(data="{not json"))
        zebra = cv.Verdict(True, "certainty", "zebra", 7, 0.99, 1, header)  # well formed, another graph's classes
        self.pub_verdict.publish(zebra.to_msg())
        super()._answer(image, header)


def test_an_invalid_verdict_is_dropped_by_the_planner(ros_context):
    """Unreadable verdicts with the step's stamp are dropped and counted; the valid one decides the step."""
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=RogueVerdicts)
    planner = _planner(parts, ros_context, step_timeout=5.0)
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph()
        res = planner.run_episode(0, 3)
    assert res.decision is not None
    assert planner.dropped["refused"] >= 3 * len(res.steps)  # three bad verdicts per capture
    assert res.decision.class_name in CLASSES


# --------------------------------------------------------------------------------------------- belief_fusion
@pytest.fixture
def fusion(ros_context):
    parts = synthetic_components()
    with bench(ros_context, BeliefFusionNode(parts, context=ros_context), (topics.EPISODE, topics.MOVE, topics.FEATURES),
               (topics.BELIEF, topics.ERRORS)) as b:
        b.parts = parts
        b.probe.publish(topics.EPISODE, episode_msg(START, seed=3))
        b.probe.publish(topics.FEATURES, features_msg(parts, START))
        assert b.spin_until(lambda: START in b.probe.stamps(topics.BELIEF))
        yield b


def _step(b, stamp, with_move=True):
    if with_move:
        b.probe.publish(topics.MOVE, move_msg(stamp))
    b.probe.publish(topics.FEATURES, features_msg(b.parts, stamp, pose=50.0))


def test_duplicate_features_are_fused_once(fusion):
    p = fusion.probe
    _step(fusion, START + 1)
    p.publish(topics.FEATURES, features_msg(fusion.parts, START + 1, pose=50.0))  # the same capture again
    p.publish(topics.FEATURES, features_msg(fusion.parts, START, pose=50.0))  # and the first one
    _step(fusion, START + 2)
    assert fusion.spin_until(lambda: START + 2 in p.stamps(topics.BELIEF))
    assert p.stamps(topics.BELIEF) == [START, START + 1, START + 2]
    assert not p.errors()
    assert dict(fusion.node.dropped) == {"duplicate": 2}


def test_a_duplicate_of_a_fused_capture_is_dropped_at_once(fusion):
    p = fusion.probe
    _step(fusion, START + 1)
    assert fusion.spin_until(lambda: START + 1 in p.stamps(topics.BELIEF))
    p.publish(topics.FEATURES, features_msg(fusion.parts, START + 1, pose=50.0))
    assert fusion.spin_until(lambda: fusion.node.dropped["duplicate"] == 1 or START + 1 in fusion.node.pending)
    assert fusion.node.dropped["duplicate"] == 1 and not fusion.node.pending


def test_out_of_order_features_are_dropped(fusion):
    p = fusion.probe
    _step(fusion, START + 5)
    assert fusion.spin_until(lambda: START + 5 in p.stamps(topics.BELIEF))
    _step(fusion, START + 3)  # older than what was fused
    _step(fusion, START + 6)
    assert fusion.spin_until(lambda: START + 6 in p.stamps(topics.BELIEF))
    assert p.stamps(topics.BELIEF) == [START, START + 5, START + 6]
    assert dict(fusion.node.dropped) == {"stale": 2}  # its move and its features


def test_features_from_before_the_episode_are_not_fused(fusion):
    p = fusion.probe
    _step(fusion, START - 10)
    _step(fusion, START + 1)
    assert fusion.spin_until(lambda: START + 1 in p.stamps(topics.BELIEF))
    assert START - 10 not in p.stamps(topics.BELIEF)


def test_an_image_with_no_move_before_it_is_not_fused(fusion):
    p = fusion.probe
    _step(fusion, START + 1, with_move=False)
    _step(fusion, START + 2)
    assert fusion.spin_until(lambda: START + 2 in p.stamps(topics.BELIEF))
    assert p.stamps(topics.BELIEF) == [START, START + 2]
    # a capture whose move arrives after its features waits for it (the two topics have no order)
    p.publish(topics.FEATURES, features_msg(fusion.parts, START + 3))
    p.publish(topics.MOVE, move_msg(START + 3))
    assert fusion.spin_until(lambda: START + 3 in p.stamps(topics.BELIEF))
    # held while it could still be fused; dropped (counted) once a later capture was fused
    assert START + 1 not in fusion.node.pending and dict(fusion.node.dropped) == {"stale": 1}


def _orphans(b, n: int) -> None:
    """``n`` captures without a move, one at a time (a burst would overflow the keep-last-10 lock-step queue)."""
    from avr_nodes.nodes.belief_fusion import MAX_PENDING

    for i in range(n):
        before = len(b.node.pending) + dropped(b.node)
        _step(b, START + 10 + i, with_move=False)
        assert b.spin_until(lambda n=before: len(b.node.pending) + dropped(b.node) > n)
        assert len(b.node.pending) <= MAX_PENDING


def test_orphan_features_are_bounded_and_counted(fusion):
    """Captures whose move never comes are held for a while, then dropped and counted: memory stays bounded."""
    from avr_nodes.nodes.belief_fusion import MAX_PENDING

    p = fusion.probe
    _orphans(fusion, MAX_PENDING + 20)
    assert len(fusion.node.pending) == MAX_PENDING
    assert fusion.node.dropped["orphan"] == 20
    _step(fusion, START + 1000)
    assert fusion.spin_until(lambda: START + 1000 in p.stamps(topics.BELIEF))
    assert p.stamps(topics.BELIEF) == [START, START + 1000]


def test_a_failing_episode_start_stops_that_episode_at_once_and_the_next_one_runs(ros_context):
    """belief_fusion cannot build its filter for one episode: the planner stops it with the node's message (no
    timeout wait), and the next episode runs normally."""
    parts = synthetic_components()
    make_filter, calls = parts.make_filter, {"n": 0}

    def flaky(rng):
        calls["n"] += 1
        if calls["n"] == 1:
            raise MemoryError("no room for the particles")
        return make_filter(rng)

    parts.make_filter = flaky
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=FakeSimulator)
    planner = _planner(parts, ros_context, step_timeout=60.0)
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph()
        began = time.monotonic()
        with pytest.raises(StepError, match=r"belief_fusion: cannot start episode 0: MemoryError: no room"):
            planner.run_episode(0, 1)
        assert time.monotonic() - began < 30.0  # at once, not after the 60 s step timeout
        res = planner.run_episode(1, 2)
    assert res.decision is not None
