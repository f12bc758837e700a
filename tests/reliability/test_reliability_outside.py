"""Case 6 of issue 20, the graph side: what comes from outside is bounded or read, never echoed whole or ignored.

A huge name is clipped in log lines, ``avr/errors`` and ``avr/sim/status`` (``nodes.common.clip``); a move of
1e300 rad is refused naming the move (simulator) and never taken from ``avr/next_move`` (planner);
``-p scenario:=figures`` is the planner's scenario; a malformed ``--ros-args -p`` is one line, no traceback."""
from __future__ import annotations

import subprocess
from dataclasses import replace

import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import String

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.core.termination import Termination
from avr_nodes.nodes.common import MAX_REPORT, clip
from avr_nodes.nodes.planner import PlannerNode, StepError, make_graph_nodes
from avr_nodes.nodes.planner.cli import _parse
from avr_nodes.nodes.termination import TerminationNode
from avr_nodes.nodes.viewpoint_policy import ViewpointPolicyNode
from avr_sim.sim_node import SimulatorNode
from support.nodes_harness import CLASSES, FakeSimulator, spinning, synthetic_components
from support.reliability_harness import START, bench, episode_msg, header
from support.ros import installed

HUGE = "x" * 900_000  # under the payloads' 1 000 000-character bound: it reaches the nodes


def test_clip_keeps_short_text_and_notes_the_length_of_long_text():
    assert clip("short") == "short"
    assert clip("y" * 500) == "y" * 200 + "... (500 characters)"


@pytest.mark.ros
def test_a_huge_object_name_is_clipped_in_the_simulator_status_and_log(ros_context, tmp_path, capfd):
    node = SimulatorNode(context=ros_context, parameter_overrides=[Parameter("width", value=16),
                                                                   Parameter("height", value=16),
                                                                   Parameter("cache_dir", value=str(tmp_path))])
    with bench(ros_context, node, (topics.SIM_RESET,), (topics.SIM_STATUS,)) as b:
        b.probe.publish(topics.SIM_RESET, cv.ResetRequest(HUGE, np.array([0.0]), 1, header(START)).to_msg())
        assert b.spin_until(lambda: any(s.level == "error" for s in b.probe.status()))
    err = next(s for s in b.probe.status() if s.level == "error")
    assert "unknown object" in err.message and "(900002 characters)" in err.message and len(err.message) < MAX_REPORT
    assert max(len(line) for line in capfd.readouterr().err.splitlines()) < MAX_REPORT + 200


@pytest.mark.ros
def test_a_huge_scenario_name_in_an_episode_start_is_clipped_in_the_refusal(ros_context):
    with bench(ros_context, TerminationNode(synthetic_components(), context=ros_context), (topics.EPISODE,),
               (topics.ERRORS,)) as b:
        ep = replace(cv.EpisodeStart.from_msg(episode_msg(START)), scenario=HUGE, fingerprints={"termination": "f00"})
        b.probe.publish(topics.EPISODE, ep.to_msg())
        assert b.spin_until(lambda: b.probe.error_for(START) is not None)
    msg = b.probe.error_for(START).message
    assert "refusing episode" in msg and "(900002 characters)" in msg and len(msg) <= MAX_REPORT + 30


@pytest.mark.ros
def test_the_simulator_refuses_a_move_of_1e300_rad_naming_the_move(ros_context, tmp_path):
    node = SimulatorNode(context=ros_context, parameter_overrides=[Parameter("width", value=16),
                                                                   Parameter("height", value=16),
                                                                   Parameter("cache_dir", value=str(tmp_path))])
    with bench(ros_context, node, (topics.SIM_RESET, topics.MOVE), (topics.IMAGE, topics.SIM_STATUS)) as b:
        b.probe.publish(topics.SIM_RESET, cv.ResetRequest("A1", np.array([0.0]), 1, header(START)).to_msg())
        assert b.spin_until(lambda: START in b.probe.stamps(topics.IMAGE))
        msg = cv.move_to_msg([0.0], header(START + 1))
        msg.vector.x = 1e300
        b.probe.publish(topics.MOVE, msg)
        assert b.spin_until(lambda: any(s.level == "error" for s in b.probe.status()))
    err = next(s for s in b.probe.status() if s.level == "error")
    assert "refused move" in err.message and "beyond" in err.message and START + 1 not in b.probe.stamps(topics.IMAGE)


class HugeMoves(ViewpointPolicyNode):
    """Proposes 1e300 rad (5.7e301 degrees) instead of its move."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        real = self.pub.publish

        def publish(msg):
            msg.vector.x = 1e300
            real(msg)

        self.pub.publish = publish


@pytest.mark.ros
def test_the_planner_never_commands_a_move_of_1e300_rad(ros_context, monkeypatch):
    from avr_nodes.nodes import viewpoint_policy

    monkeypatch.setattr(viewpoint_policy, "ViewpointPolicyNode", HugeMoves)
    parts = synthetic_components()
    parts.termination = Termination(1.0, parts.termination.t_max, len(CLASSES))  # a move is always needed
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=FakeSimulator)
    assert any(isinstance(n, HugeMoves) for n in nodes)
    planner = PlannerNode(parts, context=ros_context, parameter_overrides=[Parameter("step_timeout", value=2.0)])
    moved = []
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph()
        sub = topics.create_subscription(planner, topics.MOVE, moved.append)
        with pytest.raises(StepError, match="no message on 'avr/next_move'"):  # the proposal was refused
            planner.run_episode(0, 4)
        assert planner.dropped["refused"] >= 1
    assert moved == [] and sub


def test_p_scenario_is_the_planners_scenario():
    ns, _ = _parse(["--ros-args", "-p", "scenario:=figures"])
    assert ns.scenario == "figures"
    with pytest.raises(SystemExit):
        _parse(["--scenario", "cups", "--ros-args", "-p", "scenario:=figures"])


def test_a_malformed_ros_argument_is_one_line_not_a_traceback():
    env, path = installed("avr_nodes", "termination")
    out = subprocess.run([str(path), "--ros-args", "-p", "scenario"], env=env, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode != 0
    assert "Traceback" not in out.stderr and "cannot read the ROS arguments" in out.stderr, out.stderr
    assert "-p name:=value" in out.stderr


class FloodingSimulator(FakeSimulator):
    """Answers every request, then adds images of stamps nobody asked for and an unreadable episode start (what a
    bag recorded during a flood holds)."""

    def _answer(self, image, header):
        super()._answer(image, header)
        if not hasattr(self, "pub_flood"):  # made late: a publisher on avr/episode at start-up is a second planner
            self.pub_flood = topics.create_publisher(self, topics.EPISODE)
        stamp = cv.stamp_to_ns(header)
        for k in range(1, 6):
            self.pub_image.publish(cv.image_to_msg(np.zeros_like(image), cv.make_header(stamp + k, header.frame_id)))
        self.pub_flood.publish(String(data="{not json"))


@pytest.mark.ros
def test_replay_of_a_bag_recorded_during_a_flood_reports_what_it_skipped(ros_context_factory, tmp_path):
    import uuid

    from avr_nodes.bags.recorded import load_recording
    from avr_nodes.bags.recorder import Recorder
    from avr_nodes.bags.replay import replay
    from avr_nodes.nodes.belief_fusion import BeliefFusionNode
    from avr_nodes.nodes.feature_extractor import FeatureExtractorNode

    ctx, parts, bag = ros_context_factory(), synthetic_components(), tmp_path / "flood"
    ns = f"/flood_{uuid.uuid4().hex[:6]}"
    graph = [FloodingSimulator(context=ctx, namespace=ns), FeatureExtractorNode(parts, context=ctx, namespace=ns),
             BeliefFusionNode(parts, context=ctx, namespace=ns),
             ViewpointPolicyNode(parts, context=ctx, namespace=ns, parameter_overrides=[Parameter("policy", value="random")]),
             TerminationNode(parts, context=ctx, namespace=ns)]
    recorder = Recorder(context=ctx, bag_path=bag, namespace=ns, custom_data={"scenario": "synthetic"})
    planner = PlannerNode(parts, context=ctx, namespace=ns, parameter_overrides=[Parameter("step_timeout", value=10.0)])
    with spinning(ctx, [*graph, recorder, planner]):
        planner.wait_for_graph()
        assert recorder.wait_for_publishers()
        results = [planner.run_episode(i, s) for i, s in enumerate((3, 4))]
        recorder.close()
    episodes, _ = load_recording(bag)  # was: BagError "cannot be decoded" / "the bag is incomplete"
    assert [len(e.steps) for e in episodes] == [len(r.steps) for r in results]
    assert sum(e.skipped[f"unsolicited image on {ns}/avr/image"] for e in episodes) >= 5
    assert episodes[0].skipped[f"unreadable message on {ns}/avr/episode"] >= 1
    lines: list[str] = []
    replayed = replay(bag, synthetic_components(), ros_context_factory(), printer=lines.append)
    assert all(r.match for r in replayed)
    assert any(line.startswith("skipped (no part of any step): ") and "unsolicited image" in line for line in lines)
