"""Case 3 of issue 20 (views nobody asked for): termination counts only beliefs of the episode's captures (the
episode start's stamp and the moves' stamps); an unsolicited belief is refused naming its stamp; the planner
refuses a verdict whose view count is not its own (the episode fails with that reason, no wrong decision)."""
from __future__ import annotations

import pytest
from rclpy.parameter import Parameter

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.nodes.planner import PlannerNode, StepError, make_graph_nodes
from avr_nodes.nodes.termination import TerminationNode
from support.nodes_harness import CLASSES, SPACE, FakeSimulator, spinning, synthetic_components
from support.reliability_harness import START, ask_for, belief_cloud, bench, episode_msg, uniform_belief

pytestmark = pytest.mark.ros


def test_termination_counts_only_the_captures_asked_for(ros_context):
    with bench(ros_context, TerminationNode(synthetic_components(), context=ros_context),
               (topics.EPISODE, topics.MOVE, topics.BELIEF), (topics.TERMINATION, topics.ERRORS)) as b:
        p = b.probe
        cloud = belief_cloud(uniform_belief(CLASSES, SPACE), START)
        p.publish(topics.EPISODE, episode_msg(START))
        p.publish(topics.BELIEF, cloud)
        assert b.spin_until(lambda: START in p.stamps(topics.TERMINATION))
        strays = [START + 10 + i for i in range(7)]  # 7 beliefs nobody asked for
        for s in strays:
            p.publish(topics.BELIEF, belief_cloud(uniform_belief(CLASSES, SPACE), s))
        asked = START + 100
        ask_for(b, [asked])
        p.publish(topics.BELIEF, belief_cloud(uniform_belief(CLASSES, SPACE), asked))
        assert b.spin_until(lambda: asked in p.stamps(topics.TERMINATION)
                            and all(p.error_for(s) is not None for s in strays))
        assert p.stamps(topics.TERMINATION) == [START, asked]
        assert cv.Verdict.from_msg(p.got[topics.TERMINATION.name][-1]).t == 2
        for s in strays:
            msg = p.error_for(s).message
            assert "unsolicited belief" in msg and f"stamp {s}" in msg and "not counted" in msg
        assert b.node.dropped["unsolicited"] == 7


def test_a_belief_arriving_before_its_move_is_held_and_counted(ros_context):
    with bench(ros_context, TerminationNode(synthetic_components(), context=ros_context),
               (topics.EPISODE, topics.MOVE, topics.BELIEF), (topics.TERMINATION, topics.ERRORS)) as b:
        p = b.probe
        p.publish(topics.EPISODE, episode_msg(START))
        p.publish(topics.BELIEF, belief_cloud(uniform_belief(CLASSES, SPACE), START))
        assert b.spin_until(lambda: START in p.stamps(topics.TERMINATION))
        p.publish(topics.BELIEF, belief_cloud(uniform_belief(CLASSES, SPACE), START + 1))  # its move comes later
        assert not b.spin_until(lambda: START + 1 in p.stamps(topics.TERMINATION), timeout=0.5)
        ask_for(b, [START + 1])
        assert b.spin_until(lambda: START + 1 in p.stamps(topics.TERMINATION))
        assert cv.Verdict.from_msg(p.got[topics.TERMINATION.name][-1]).t == 2 and not p.errors()


def test_the_planner_refuses_a_verdict_that_counts_other_views(ros_context):
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=FakeSimulator)
    termination = next(n for n in nodes if isinstance(n, TerminationNode))
    planner = PlannerNode(parts, context=ros_context, parameter_overrides=[Parameter("step_timeout", value=10.0)])
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph()
        original = termination.begin_episode

        def miscount(ep):  # as if three beliefs nobody asked for had been counted
            original(ep)
            termination.t = 3

        termination.begin_episode = miscount
        with pytest.raises(StepError, match="termination's verdict counts 4 views, this planner asked for 1"):
            planner.run_episode(0, 4)
        termination.begin_episode = original
        result = planner.run_episode(1, 5)  # the next episode runs
        assert result.decision is not None and result.decision.views == len(result.steps)
