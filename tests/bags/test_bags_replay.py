"""Replay: a recorded run fed back through the recognition nodes reproduces its beliefs and decisions."""
from __future__ import annotations

import uuid
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy")

from rclpy.parameter import Parameter  # noqa: E402

from avr_nodes import bags as R  # noqa: E402
from avr_nodes.bags.recorder import Recorder  # noqa: E402
from avr_nodes.bags.replay import load_recording, main, replay  # noqa: E402
from avr_nodes.nodes.planner import PlannerNode, run  # noqa: E402
from support.nodes_harness import FakeSimulator, spinning, synthetic_components  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "bags" / "cups_sample"


def _record_run(ctx, bag: Path, episodes: int = 2, seed: int = 3, custom_data: dict[str, str] | None = None):
    """A synthetic-scenario run of the whole graph with a Recorder on every topic (like the planner's)."""
    from avr_nodes.nodes.belief_fusion import BeliefFusionNode
    from avr_nodes.nodes.feature_extractor import FeatureExtractorNode
    from avr_nodes.nodes.termination import TerminationNode
    from avr_nodes.nodes.viewpoint_policy import ViewpointPolicyNode

    parts = synthetic_components()
    ns = f"/rec_{uuid.uuid4().hex[:6]}"  # the graph in a namespace of its own: the bag's topics are /rec_.../avr/*
    graph = [FakeSimulator(context=ctx, namespace=ns), FeatureExtractorNode(parts, context=ctx, namespace=ns),
             BeliefFusionNode(parts, context=ctx, namespace=ns),
             ViewpointPolicyNode(parts, context=ctx, namespace=ns,
                                 parameter_overrides=[Parameter("policy", value="random")]),
             TerminationNode(parts, context=ctx, namespace=ns)]
    recorder = Recorder(context=ctx, bag_path=bag, namespace=ns, custom_data={"scenario": "synthetic", **(custom_data or {})})
    planner = PlannerNode(parts, context=ctx, namespace=ns, parameter_overrides=[Parameter("step_timeout", value=10.0)])
    with spinning(ctx, [*graph, recorder, planner]):
        results = run(planner, episodes, seed, "recognize", None, printer=lambda *_: None)
        summary = recorder.close()
    return parts, results, summary, ns


def test_replay_reproduces_a_recorded_run(ros_context_factory, tmp_path: Path) -> None:
    bag = tmp_path / "run"
    parts, results, summary, ns = _record_run(ros_context_factory(), bag)
    assert summary.dropped == 0 and summary.error is None
    views, n = sum(len(r.steps) for r in results), len(results)
    per_view = ("image", "camera_pose", "features", "belief", "class_probabilities", "termination", "pose_estimate",
                "next_move")
    expected = {**{f"{ns}/avr/{t}": views for t in per_view}, f"{ns}/avr/move": views - n,
                f"{ns}/avr/episode": n, f"{ns}/avr/sim/reset": n, f"{ns}/avr/decision": n}
    assert {k: v for k, v in summary.written.items() if k in expected} == expected  # every message of the loop
    episodes, names = load_recording(bag)
    assert [len(e.steps) for e in episodes] == [len(r.steps) for r in results]
    assert [e.decision.class_name for e in episodes] == [r.decision.class_name for r in results]

    lines: list[str] = []
    replayed = replay(bag, synthetic_components(), ros_context_factory(), printer=lines.append)
    assert len(replayed) == len(results)
    for rep, res in zip(replayed, results):
        assert rep.match and rep.decision_match
        assert [s.t for s in rep.steps] == [s.t for s in res.steps]
        for rs, s in zip(rep.steps, res.steps):
            np.testing.assert_allclose(rs.probabilities, s.probabilities, atol=1e-6, rtol=0)
            assert rs.verdict.class_name == s.top_class and abs(rs.verdict.certainty - s.certainty) <= 1e-6
            if s.move is None:
                assert rs.move is None
            else:
                np.testing.assert_allclose(rs.move, s.move, atol=1e-9)
        assert rep.decision.class_name == res.decision.class_name
    text = "\n".join(lines)
    assert "top class" in text and "match" in text and "MISMATCH" not in text and "NO:" not in text
    assert text.count(": match") == len(results)


def test_a_recognize_mode_bag_has_no_true_class_though_its_resets_name_the_object(ros_context_factory,
                                                                                  tmp_path: Path) -> None:
    bag = tmp_path / "recognize"
    _record_run(ros_context_factory(), bag, episodes=1, custom_data={"mode": "recognize"})
    resets = [m for m in R.read_messages(bag) if m.topic.endswith("/avr/sim/reset")]
    assert resets, "the reset request names the object the simulator places"
    episodes, _ = load_recording(bag)
    assert [e.true_class for e in episodes] == [None]
    lines: list[str] = []
    replayed = replay(bag, synthetic_components(), ros_context_factory(), printer=lines.append)
    assert replayed[0].true_class is None and replayed[0].match
    text = "\n".join(lines)
    assert "(seed 3, recognize): no true class," in text
    classes = set(synthetic_components().class_names)
    rows = [line.split() for line in text.splitlines() if line[:3].strip().isdigit()]
    assert rows and all(sum(w in classes for w in r) == 1 for r in rows)  # the top class only: the true one blank
    evaluated = tmp_path / "evaluate"  # an evaluate-mode bag: the placed object is the true class
    _record_run(ros_context_factory(), evaluated, episodes=1, custom_data={"mode": "evaluate"})
    assert load_recording(evaluated)[0][0].true_class is not None


def test_replay_detects_a_different_belief(ros_context_factory, tmp_path: Path) -> None:
    bag = tmp_path / "run"
    _record_run(ros_context_factory(), bag, episodes=1)
    lines: list[str] = []
    other = synthetic_components(n_particles=200)  # not the filter that made the recording
    replayed = replay(bag, other, ros_context_factory(), printer=lines.append)
    assert not replayed[0].match
    assert any("class probabilities differ" in s.why for s in replayed[0].steps)
    assert "NO: class probabilities differ" in "\n".join(lines)


def test_replay_at_a_rate_paces_the_steps(ros_context_factory, tmp_path: Path) -> None:
    bag = tmp_path / "run"
    _record_run(ros_context_factory(), bag, episodes=1)
    replayed = replay(bag, synthetic_components(), ros_context_factory(), rate=4.0, episodes=[0],
                      printer=lambda *_: None)
    assert len(replayed) == 1 and replayed[0].match
    with pytest.raises(ValueError, match="rate must be a positive factor"):
        replay(bag, synthetic_components(), ros_context_factory(), rate=0.0)
    with pytest.raises(ValueError, match=r"episode\(s\) \[5\] not in bag"):
        replay(bag, synthetic_components(), ros_context_factory(), episodes=[5])


def test_replay_of_a_bad_bag_names_the_file_and_topic(tmp_path: Path, capsys) -> None:
    bag = tmp_path / "bag"
    with R.BagWriter(bag, [R.TopicSpec("/avr/episode", "std_msgs/msg/String"),
                           R.TopicSpec("/avr/image", "sensor_msgs/msg/Image")]) as w:
        ts = R.typestore()
        w.put("/avr/episode", 1, ts.serialize_cdr(ts.types["std_msgs/msg/String"](data="{}"), "std_msgs/msg/String"))
    with pytest.raises(R.BagError) as e:
        load_recording(bag)
    assert str(bag) in str(e.value) and "/avr/image" in str(e.value) and "/avr/belief" in str(e.value)
    assert main([str(bag)]) == 2
    err = capsys.readouterr().err
    assert str(bag) in err and "/avr/belief" in err
    assert main([str(tmp_path / "nowhere")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_replaying_the_sample_bag_gives_the_recorded_decision(ros_context, capsys) -> None:
    """bags/cups_sample (see bags/README.md): a real cups episode of the planner's graph on the simulator."""
    from avr_nodes.nodes import components

    info = R.open_bag(SAMPLE, ["/avr/image", "/avr/move", "/avr/belief", "/avr/termination", "/avr/decision"])
    assert sum(f.stat().st_size for f in SAMPLE.iterdir()) < 5 * 2**20
    parts = components.load(info.custom_data["scenario"])
    replayed = replay(SAMPLE, parts, ros_context, printer=lambda *_: None)
    assert len(replayed) == 1 and len(replayed[0].steps) == info.topics["/avr/image"].message_count
    for rep in replayed:
        assert rep.recorded_decision is not None
        assert rep.decision_match and all(s.match for s in rep.steps), (
            f"{[s.why for s in rep.steps]}: if the cups model or the recognition code changed on purpose, re-record "
            f"bags/cups_sample as bags/README.md says")
        for s in rep.steps:
            np.testing.assert_allclose(s.probabilities, s.recorded_probabilities, atol=1e-6, rtol=0)
    # the replay executable's main(): same table, exit status 0 when everything matches
    assert main([str(SAMPLE)]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.rstrip().endswith(" yes")]
    assert len(rows) == len(replayed[0].steps) and out.count(": match") == 1


def test_a_node_error_during_replay_is_reported(ros_context, tmp_path: Path) -> None:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Image, PointCloud2

    from avr_interfaces import conversions as cv
    from avr_nodes.bags.replay import ReplayError

    stamp = 5_000_000_000
    header = cv.make_header(stamp, "avr_object")
    bad = Image(header=header, height=2, width=2, encoding="32FC1", step=8, data=bytes(16))  # not a camera image
    msgs = {
        "/avr/episode": cv.EpisodeStart(0, 1, "recognize", header).to_msg(),
        "/avr/image": bad,
        "/avr/belief": PointCloud2(header=header),
        "/avr/termination": cv.Verdict(False, "", "stripes_a", 0, 0.4, 1, header).to_msg(),
    }
    types = {"/avr/episode": "std_msgs/msg/String", "/avr/image": "sensor_msgs/msg/Image",
             "/avr/belief": "sensor_msgs/msg/PointCloud2", "/avr/termination": "std_msgs/msg/String"}
    bag = tmp_path / "bad_image"
    with R.BagWriter(bag, [R.TopicSpec(k, v) for k, v in types.items()]) as w:
        for i, (topic, msg) in enumerate(msgs.items()):
            w.put(topic, stamp + i, serialize_message(msg))
    with pytest.raises(ReplayError, match="feature_extractor: cannot extract features"):
        replay(bag, synthetic_components(), ros_context, printer=lambda *_: None, step_timeout=10.0)
