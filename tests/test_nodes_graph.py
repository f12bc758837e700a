"""The node graph in one process (own context per test) on a synthetic scenario and a stand-in simulator."""
from __future__ import annotations

import pytest
from rclpy.parameter import Parameter
from test_nodes_harness import FakeSimulator, spinning, synthetic_components

from avr_nodes.nodes.planner import PlannerNode, StepError, make_graph_nodes, run

pytestmark = pytest.mark.ros


def _planner(parts, ctx, **params):
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    return PlannerNode(parts, context=ctx, parameter_overrides=overrides)


def test_an_episode_runs_lock_step_and_decides(ros_context, tmp_path):
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=FakeSimulator)
    planner = _planner(parts, ros_context, step_timeout=5.0)
    lines: list[str] = []
    with spinning(ros_context, [*nodes, planner]):
        results = run(planner, 2, 3, "recognize", tmp_path, printer=lines.append)
    for res in results:
        assert res.decision is not None and 1 <= res.decision.views <= 5
        assert [s.t for s in res.steps] == list(range(1, len(res.steps) + 1))
        assert len(res.moves) == len(res.steps) - 1
        assert all(s.true_pose is not None and s.pose_error is not None for s in res.steps)
        assert (tmp_path / f"episode_{res.episode:03d}.png").stat().st_size > 1000
    text = "\n".join(lines)
    assert "decision:" in text and "summary: 2 episodes" in text


def test_a_missing_node_is_named_in_the_timeout(ros_context):
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=FakeSimulator)
    extractor = next(n for n in nodes if n.get_name() == "feature_extractor")
    nodes.remove(extractor)
    extractor.destroy_node()
    planner = _planner(parts, ros_context, step_timeout=1.0)
    with spinning(ros_context, [*nodes, planner]):
        with pytest.raises(StepError, match="feature_extractor"):
            planner.wait_for_graph(timeout=0.5)
        with pytest.raises(StepError, match=r"no message on 'avr/features'.*feature_extractor"):
            planner.run_episode(0, 1)
