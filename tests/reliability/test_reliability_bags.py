"""Reliability of recorded runs: a disk that fills up while the graph records, a truncated bag, a lost metadata.yaml.

The recorder (avr_nodes.bags.recorder) records a real graph run on the test's context (synthetic scenario,
stand-in simulator). A write error stops the recording, not the run; what was written before stays a
readable bag; damaged bags give a BagError naming the file, and ``recover_bag`` rescues the complete prefix.
"""
from __future__ import annotations

import pytest
from rclpy.parameter import Parameter

from avr_interfaces import conversions as cv
from avr_nodes import bags as R
from avr_nodes.bags.recorder import Recorder
from avr_nodes.nodes.planner import PlannerNode, make_graph_nodes
from support.nodes_harness import FakeSimulator, spinning, synthetic_components

pytestmark = pytest.mark.ros


def _record_run(ctx, bag, fail_after: int | None = None, episodes=(0,)):
    """Run ``episodes`` while recording every avr topic into ``bag``; the disk is 'full' after ``fail_after`` writes."""
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ctx, "random", simulator_factory=FakeSimulator)
    planner = PlannerNode(parts, context=ctx, parameter_overrides=[Parameter("step_timeout", value=10.0)])
    recorder = Recorder(context=ctx, bag_path=bag, flush_interval=0.05)
    if fail_after is not None:
        inner = recorder._writer._writer
        real_write, calls = inner.write, {"n": 0}

        def full_disk(conn, stamp, data):
            calls["n"] += 1
            if calls["n"] > fail_after:
                raise OSError(28, "No space left on device")
            real_write(conn, stamp, data)

        inner.write = full_disk
    with spinning(ctx, [*nodes, planner, recorder]):
        planner.wait_for_graph()
        assert recorder.wait_for_publishers(timeout=10.0)
        results = [planner.run_episode(i, 7 + i) for i in episodes]
        summary = recorder.close()
    return results, summary


def test_disk_full_while_recording_stops_the_recording_not_the_run(ros_context, tmp_path):
    bag = tmp_path / "run"
    results, summary = _record_run(ros_context, bag, fail_after=12, episodes=(0, 1))
    assert all(r.decision is not None for r in results)  # both episodes ran to their decision
    assert summary.message_count == 12 and summary.dropped > 0
    assert "No space left on device" in summary.error and str(bag) in summary.error
    assert "the 12 messages written before are kept" in summary.error
    info = R.open_bag(bag)  # closed properly: metadata.yaml and a complete MCAP file
    assert info.message_count == 12
    messages = list(R.read_messages(bag))
    assert len(messages) == 12
    for m in messages:
        m.decode()  # every kept message decodes


@pytest.fixture(scope="module")
def recorded_once(tmp_path_factory):
    """One clean recorded run (on a context of its own, shut down before any test uses the bag)."""
    import rclpy

    from support.ros import TEST_DOMAIN_ID

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=TEST_DOMAIN_ID)
    try:
        bag = tmp_path_factory.mktemp("recorded") / "run"
        results, summary = _record_run(ctx, bag, episodes=(0, 1))
    finally:
        rclpy.shutdown(context=ctx)
    assert summary.error is None and summary.dropped == 0
    return bag, results, summary


@pytest.fixture
def recorded(recorded_once, tmp_path):
    """A copy of the recorded bag that the test may damage."""
    import shutil

    bag, results, summary = recorded_once
    copy = tmp_path / "run"
    shutil.copytree(bag, copy)
    return copy, results, summary


def _chunks(mcap):
    """(start, length) of every chunk of a complete MCAP file, from its summary."""
    from mcap.reader import make_reader

    with mcap.open("rb") as f:
        summary = make_reader(f).get_summary()
    return sorted((c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes)


@pytest.mark.parametrize("cut", ["inside_the_last_chunk", "after_the_last_chunk"])
def test_a_truncated_bag_is_named_and_its_complete_prefix_recovered(recorded, cut):
    bag, results, summary = recorded
    mcap = next(bag.glob("*.mcap"))
    chunks = _chunks(mcap)
    assert len(chunks) >= 2, chunks  # the recorder flushed a chunk every 0.05 s during the run
    start, length = chunks[-1]
    keep = start + length // 2 if cut == "inside_the_last_chunk" else start + length  # the latter: summary lost
    with mcap.open("r+b") as f:
        f.truncate(keep)
    with pytest.raises(R.BagError, match="truncated or corrupt") as e:
        list(R.read_messages(bag))
    assert str(mcap) in str(e.value)
    rescued = R.recover_bag(bag)
    if cut == "inside_the_last_chunk":
        assert 0 < rescued.message_count < summary.message_count
    else:
        assert rescued.message_count == summary.message_count
    kept = list(R.read_messages(rescued.path))
    assert len(kept) == rescued.message_count
    for m in kept:
        m.decode()
    assert mcap.stat().st_size == keep  # the damaged original is left as it was


def test_a_bag_cut_before_its_first_complete_record_says_so(recorded):
    bag, _, _ = recorded
    mcap = next(bag.glob("*.mcap"))
    with mcap.open("r+b") as f:
        f.truncate(40)
    with pytest.raises(R.BagError, match="truncated or corrupt|cannot be opened") as e:
        list(R.read_messages(bag))
    assert str(bag) in str(e.value)
    with pytest.raises(R.BagError, match=r"holds no complete channel record .*nothing to recover") as e:
        R.recover_bag(bag)
    assert str(mcap) in str(e.value)


def test_a_bag_without_metadata_is_named_and_recovered_whole(recorded):
    bag, results, summary = recorded
    (bag / "metadata.yaml").unlink()
    with pytest.raises(R.BagError, match=r"metadata\.yaml is missing") as e:
        R.open_bag(bag)
    assert str(bag) in str(e.value)
    rescued = R.recover_bag(bag)
    assert rescued.message_count == summary.message_count
    assert R.message_counts(rescued.path) == {k: v for k, v in summary.written.items() if v}
    decisions = [cv.Decision.from_msg(_string(m)) for m in R.read_messages(rescued.path, ["/avr/decision"])]
    assert [d.views for d in decisions] == [r.decision.views for r in results]


def _string(message):
    from std_msgs.msg import String

    return String(data=message.decode().data)


def test_a_bag_in_an_unwritable_place_is_refused_at_start(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises((R.BagError, OSError)) as e:
        R.BagWriter(blocker / "run", [R.TopicSpec("/avr/decision", "std_msgs/msg/String")])
    assert str(blocker) in str(e.value)
