"""Operation versus evaluation: the planner's default ``recognize`` mode reports the decision (class, certainty,
pose, views) without a true class and without correct / WRONG; ``evaluate`` (simulator only) scores it."""
from __future__ import annotations

import json
import time

import pytest
from rclpy.parameter import Parameter

from avr_interfaces import topics
from avr_nodes.nodes.planner import MODES, PlannerNode, StepError, make_graph_nodes, run
from avr_nodes.nodes.planner.arm_layout import use_layout
from avr_nodes.nodes.planner.cli import _parse
from avr_nodes.nodes.planner.report import decision_line
from support.nodes_harness import CLASSES, FakeSimulator, spinning, synthetic_components

pytestmark = pytest.mark.ros


def _planner(parts, ctx, **params):
    return PlannerNode(parts, context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def _run(ctx, mode, episodes=2):
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ctx, "random", simulator_factory=FakeSimulator)
    planner = _planner(parts, ctx, step_timeout=10.0)
    starts: list[str] = []
    topics.create_subscription(planner, topics.EPISODE, lambda m: starts.append(m.data))
    decisions: list[str] = []
    topics.create_subscription(planner, topics.DECISION, lambda m: decisions.append(m.data))
    lines: list[str] = []
    with spinning(ctx, [*nodes, planner]):
        results = run(planner, episodes, 3, mode, None, printer=lines.append)
        deadline = time.monotonic() + 10.0  # the last decision is on its way to the subscription
        while len(decisions) < episodes and time.monotonic() < deadline:
            time.sleep(0.02)
    return results, "\n".join(lines), [json.loads(s) for s in starts], [json.loads(d) for d in decisions]


def test_the_modes_and_the_default():
    assert MODES == ("evaluate", "recognize", "train")
    assert _parse([])[0].mode is None  # the node parameter's default applies: recognize
    assert _parse(["--mode", "evaluate"])[0].mode == "evaluate"


def test_recognize_reports_the_decision_without_ground_truth(ros_context):
    results, text, starts, decisions = _run(ros_context, "recognize")
    assert "correct" not in text and "WRONG" not in text and "true class" not in text
    assert "recognition rate" not in text and "pose err" not in text
    for res in results:
        assert res.true_class is None and not res.correct
        assert all(s.pose_error is None for s in res.steps)
        d = res.decision
        assert d is not None and d.true_class is None and d.pose_error_deg is None and d.class_name in CLASSES
        assert f"{decision_line(d.class_name, d.certainty, d.reason, d.views)}, pose " in text
    assert "summary: 2 episodes, mean views" in text and "decisions: " in text
    assert [s["mode"] for s in starts] == ["recognize", "recognize"]
    assert all(d["true_class"] is None for d in decisions)


def test_evaluate_scores_the_decision(ros_context):
    results, text, starts, decisions = _run(ros_context, "evaluate")
    assert "true class" in text and "recognition rate" in text
    for res in results:
        assert res.true_class in CLASSES and all(s.pose_error is not None for s in res.steps)
        assert ("-- correct" in text) if res.correct else (f"WRONG, true {res.true_class}" in text)
    assert [s["mode"] for s in starts] == ["recognize", "recognize"]  # the wire's mode names stay
    assert [d["true_class"] for d in decisions] == [r.true_class for r in results]


def test_evaluate_without_a_placing_simulator_is_refused(ros_context):
    """The robot layout of a real arm: nobody takes avr/sim/place, so nothing can be scored."""
    from test_arm_layout import SilentCapture

    parts = synthetic_components()
    nodes = [*make_graph_nodes(parts, ros_context, "random", with_simulator=False), SilentCapture(context=ros_context)]
    planner = _planner(parts, ros_context, step_timeout=1.0)
    use_layout(planner, "robot")
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph(timeout=10.0)
        with pytest.raises(StepError, match=r"mode evaluate needs a simulator that places the object.*"
                                            r"'avr/sim/place'.*--mode recognize"):
            planner.run_episode(0, 1, "evaluate")
