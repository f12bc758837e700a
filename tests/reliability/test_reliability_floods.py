"""A flood of valid-looking but foreign messages on a step topic, from another process (issue 32,
item 5).

A verdict on ``avr/termination`` for a stamp of no step of this planner's, from three publishers of
an outsider, round after round as fast as it can: the planner's keep-last reader loses the oldest
unread messages, and the step's own verdict can be among them (keyless standard messages, no
content filter in rclpy: the history cannot be keyed by stamp). A step that times out under the
flood says so: the flooded topic, how many foreign messages came during the step and from how many
publishers, not "is the termination node running?" (termination did answer)."""
from __future__ import annotations

import outsider
import pytest
from rclpy.parameter import Parameter

from avr_interfaces import conversions as cv
from avr_interfaces import frames, topics
from avr_interfaces.qos import LOCKSTEP_DEPTH
from avr_nodes.nodes.inbox import StepInbox
from avr_nodes.nodes.planner import PlannerNode, StepError, make_graph_nodes
from avr_nodes.nodes.planner.diagnosis import flooded
from support.nodes_harness import FakeSimulator, spinning, synthetic_components

#: episodes tried under the flood (each either decided or failed naming the flood)
TRIES = 3


@pytest.mark.ros
def test_a_timeout_under_a_flood_names_the_flooded_topic_and_its_publishers(ros_context_factory):
    domain = outsider.domain(86)
    ctx = ros_context_factory(domain)
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ctx, "random", simulator_factory=FakeSimulator)
    planner = PlannerNode(parts, context=ctx,
                          parameter_overrides=[Parameter("step_timeout", value=3.0)])
    # valid verdicts of the scenario's classes, stamped 1 s ... 200 s after the epoch: no step's
    foreign = [cv.Verdict(False, "", parts.class_names[0], 0, 0.5, 1,
                          cv.make_header(10**9 * (i + 1), frames.OBJECT)).to_msg().data
               for i in range(200)]
    with spinning(ctx, [*nodes, planner]):
        planner.wait_for_graph()
        assert planner.run_episode(0, 1).decision is not None
        flood = {"topic": topics.TERMINATION.name, "data": foreign, "publishers": 3}
        hostile = outsider.spawn({"node": "hostile", "stream": flood,
                                  "wait_for": {topics.TERMINATION.name: 1}}, domain)
        failures = []
        try:
            outsider.wait_sent(hostile)
            for e in range(1, 1 + TRIES):
                try:
                    planner.run_episode(e, e + 1)
                except StepError as err:
                    failures.append(str(err))
        finally:
            outsider.leave(hostile)
        assert failures, "no episode was lost to the flood: the test did not flood"
        for text in failures:
            assert "is the termination node running" not in text, text
            assert ("the graph's topics were flooded during this step: 'avr/termination' got "
                    in text), text
            # the outsider's node with its three senders, and the graph's termination
            assert ("from 5 publisher(s) (the graph's termination and 4 other(s): hostile, "
                    "hostile_0," in text), text
            assert "not the termination node" in text, text
        # the flood gone, the graph runs
        assert planner.run_episode(TRIES + 1, TRIES + 2).decision is not None


def test_foreign_messages_are_counted_per_step_and_a_few_are_no_flood():
    inbox = StepInbox()
    inbox.open(10)
    for _ in range(LOCKSTEP_DEPTH):
        inbox.note_foreign(topics.TERMINATION.name)
    inbox.note_foreign(topics.BELIEF.name)  # one late answer of an earlier step: normal
    assert flooded(inbox.foreign()) == {topics.TERMINATION.name: LOCKSTEP_DEPTH}
    inbox.open(11)
    assert inbox.foreign() == {} and flooded(inbox.foreign()) == {}
