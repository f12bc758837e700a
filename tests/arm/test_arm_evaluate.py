"""Evaluate mode is honest in the robot layout: an episode is scored only when the placer acknowledged on
``avr/sim/placed`` that it placed the episode's object for the episode's reset; a subscriber of ``avr/sim/place``
(the planner's own bag recorder, a viewer) places nothing."""
from __future__ import annotations

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.bags.recorder import run_recorder
from avr_nodes.nodes.planner import PlannerNode, StepError, make_graph_nodes
from avr_nodes.nodes.planner.arm_layout import use_layout
from support.nodes_harness import FakeSimulator, spinning, synthetic_components

pytestmark = pytest.mark.ros


class Placer(Node):
    """A driver's forwarding and a placer in one: each reset request goes on to ``avr/sim/place``, and each
    placement there is acknowledged as ``answer`` (None: the request's object; '': never acknowledged)."""

    def __init__(self, answer: str | None = None, **kw):
        super().__init__("placer", **kw)
        self.answer = answer
        self.pub_place = topics.create_publisher(self, topics.SIM_PLACE)
        self.pub_placed = topics.create_publisher(self, topics.SIM_PLACED)
        self.subs = [topics.create_subscription(self, topics.SIM_RESET, self.pub_place.publish),
                     topics.create_subscription(self, topics.SIM_PLACE, self.on_place)]

    def on_place(self, msg):
        req = cv.ResetRequest.from_msg(msg)
        if self.answer != "":
            self.pub_placed.publish(cv.Placement(self.answer or req.object, 0.0, req.header).to_msg())


def _robot_layout(ctx, extra, step_timeout=2.0):
    """The synthetic graph in the robot layout: a stand-in capture producer (the driver's side) and ``extra``."""
    parts = synthetic_components()
    nodes = [*make_graph_nodes(parts, ctx, "random", simulator_factory=FakeSimulator), *extra]
    planner = PlannerNode(parts, context=ctx, parameter_overrides=[Parameter("step_timeout", value=step_timeout)])
    use_layout(planner, "robot")
    return parts, nodes, planner


def test_evaluate_without_a_placer_with_recording_on_is_refused(ros_context, tmp_path):
    """The planner's bag recorder subscribes avr/sim/place, so a subscriber count saw a placer; nobody placed the
    object, and the episode is refused instead of scored."""
    recorder = run_recorder(ros_context, "synthetic", tmp_path / "runs")
    parts, nodes, planner = _robot_layout(ros_context, [recorder])
    try:
        with spinning(ros_context, [*nodes, planner]):
            planner.wait_for_graph(timeout=10.0)
            assert planner.count_subscribers(topics.SIM_PLACE.name) >= 1  # the recorder: a subscriber, no placer
            with pytest.raises(StepError, match=r"mode evaluate needs a simulator that places the object, but nobody "
                                                r"subscribes 'avr/sim/place' .*--mode recognize"):
                planner.run_episode(0, 1, "evaluate")
            res = planner.run_episode(1, 2, "recognize")  # operation needs no placement
            assert res.decision is not None and res.true_class is None
    finally:
        recorder.close()


def test_a_subscriber_that_never_acknowledges_is_refused(ros_context):
    """Someone takes avr/sim/place (another process's recorder, a viewer) but places nothing."""
    _, nodes, planner = _robot_layout(ros_context, [], step_timeout=1.0)
    with spinning(ros_context, [*nodes, Placer("", context=ros_context), planner]):
        planner.wait_for_graph(timeout=10.0)
        with pytest.raises(StepError, match=r"mode evaluate needs a simulator that places the object, but nobody "
                                            r"acknowledged the placement of '\w+' for this episode .* on "
                                            r"'avr/sim/placed' within 1 s .*--mode recognize"):
            planner.run_episode(0, 1, "evaluate")


def test_an_acknowledgement_of_another_object_is_refused(ros_context):
    _, nodes, planner = _robot_layout(ros_context, [])
    with spinning(ros_context, [*nodes, Placer("stripes_x", context=ros_context), planner]):
        planner.wait_for_graph(timeout=10.0)
        with pytest.raises(StepError, match=r"acknowledged 'stripes_x' for this episode .* not its object"):
            planner.run_episode(0, 1, "evaluate")


def test_an_acknowledged_placement_is_scored(ros_context):
    parts, nodes, planner = _robot_layout(ros_context, [])
    placed: list[cv.Placement] = []
    probe = Node("placed_probe", context=ros_context)
    probe.sub = topics.create_subscription(probe, topics.SIM_PLACED, lambda m: placed.append(cv.Placement.from_msg(m)))
    with spinning(ros_context, [*nodes, Placer(context=ros_context), probe, planner]):
        planner.wait_for_graph(timeout=10.0)
        results = [planner.run_episode(i, 5 + i, "evaluate") for i in range(3)]
    for res in results:
        assert res.true_class in parts.class_names and res.decision is not None
        assert res.decision.true_class == res.true_class
    assert [p.object for p in placed][-3:] == [r.true_class for r in results]
