"""avr_interfaces.topics / qos: a consistent table, documented in docs/graph.md, usable over the wire."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from avr_interfaces import conversions as cv
from avr_interfaces import frames, qos, topics
from support.ros import spin_until

GRAPH_DOC = Path(__file__).resolve().parents[2] / "docs" / "graph.md"


def test_topic_table_is_consistent():
    names = [t.name for t in topics.TOPICS]
    assert len(names) == len(set(names))
    for t in topics.TOPICS:
        assert t.name.startswith("avr/") and not t.name.startswith("/"), t.name
        assert t.qos_name in qos.PROFILES and t.publishers and t.meaning
        assert t.frame_id == "" or t.frame_id in frames.ALL_FRAMES
    assert topics.topic("move") is topics.MOVE and topics.topic("avr/belief") is topics.BELIEF
    with pytest.raises(ValueError, match="unknown avr topic 'nope'"):
        topics.topic("nope")
    assert topics.IMAGE.type_name == "sensor_msgs/msg/Image"
    assert topics.BELIEF.type_name == "sensor_msgs/msg/PointCloud2"
    assert topics.MOVE.type_name == "geometry_msgs/msg/Vector3Stamped"


def test_qos_profiles():
    assert qos.LOCKSTEP.reliability == ReliabilityPolicy.RELIABLE
    assert qos.LOCKSTEP.durability == DurabilityPolicy.VOLATILE and qos.LOCKSTEP.depth >= 2
    assert qos.LATCHED.durability == DurabilityPolicy.TRANSIENT_LOCAL and qos.LATCHED.depth == 1
    assert topics.CLASS_PROBABILITIES.qos is qos.LATCHED and topics.DECISION.qos is qos.LATCHED
    with pytest.raises(ValueError, match="unknown QoS profile"):
        qos.profile("fast")


def test_graph_doc_lists_every_topic_with_its_type_and_qos():
    text = GRAPH_DOC.read_text()
    rows = {line.split("|")[1].strip().strip("`"): line for line in text.splitlines()
            if line.startswith("| `avr/")}
    assert set(rows) == {t.name for t in topics.TOPICS}
    for t in topics.TOPICS:
        row = rows[t.name]
        assert t.type_name.replace("/msg/", "/") in row, t.name
        assert t.qos_name in row, t.name
        for node in t.publishers:
            assert node in row, (t.name, node)
    assert "```mermaid" in text


@pytest.mark.ros
def test_messages_cross_the_wire_with_the_table_qos(ros_context):
    """A belief and a move go through rclpy intact; a late subscriber still gets the latched probabilities."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    pub_node = Node("iface_pub", context=ros_context)
    sub_node = Node("iface_sub", context=ros_context)
    beliefs: list = []
    moves: list = []
    probs: list = []
    topics.create_subscription(sub_node, topics.BELIEF, beliefs.append)
    topics.create_subscription(sub_node, topics.MOVE, moves.append)
    p_belief = topics.create_publisher(pub_node, topics.BELIEF)
    p_move = topics.create_publisher(pub_node, topics.MOVE)
    p_probs = topics.create_publisher(pub_node, topics.CLASS_PROBABILITIES)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(pub_node)
    ex.add_node(sub_node)
    try:
        p_probs.publish(cv.class_probabilities_to_msg(["a", "b"], [0.25, 0.75]))
        assert spin_until(ex, lambda: p_belief.get_subscription_count() > 0 and p_move.get_subscription_count() > 0)
        belief = cv.BeliefData(("a", "b"), np.array([0, 1, 1]), np.array([[10.0, 20.0], [200.0, 30.0], [5.0, 70.0]]),
                               np.array([0.25, 0.5, 0.25]))
        p_belief.publish(cv.belief_to_cloud(belief, 77))
        p_move.publish(cv.move_to_msg([30.0, -5.0], 77))
        assert spin_until(ex, lambda: beliefs and moves)
        back = cv.cloud_to_belief(beliefs[0], ("a", "b"))
        assert cv.stamp_to_ns(beliefs[0].header) == 77 == cv.stamp_to_ns(moves[0].header)
        np.testing.assert_allclose(back.poses, belief.poses, atol=1e-4)
        np.testing.assert_allclose(cv.msg_to_move(moves[0], 2), [30.0, -5.0])
        # subscribed after the publication: transient local delivers the last value
        topics.create_subscription(sub_node, topics.CLASS_PROBABILITIES, probs.append)
        assert spin_until(ex, lambda: probs)
        names, p = cv.msg_to_class_probabilities(probs[0])
        assert names == ("a", "b") and np.allclose(p, [0.25, 0.75])
    finally:
        ex.shutdown()
        pub_node.destroy_node()
        sub_node.destroy_node()


def test_a_shared_topic_is_deserialized_once_per_process_and_bad_bytes_are_dropped(ros_context):
    """Three subscribers of the belief in one process get one message object per belief (equal to what was
    sent); a different belief is a new object; bytes that are no PointCloud2 reach no callback."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    assert topics.BELIEF.shared and topics.MOVE.shared and not topics.IMAGE.shared
    pub_node = Node("shared_pub", context=ros_context)
    subs = [Node(f"shared_sub{i}", context=ros_context) for i in range(3)]
    got: list[list] = [[] for _ in subs]
    made = [topics.create_subscription(n, topics.BELIEF, g.append) for n, g in zip(subs, got)]
    assert all(s.raw for s in made)  # taken serialized
    pub = topics.create_publisher(pub_node, topics.BELIEF)
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (pub_node, *subs):
        ex.add_node(n)
    try:
        assert spin_until(ex, lambda: pub.get_subscription_count() >= 3)
        beliefs = [cv.BeliefData(("a", "b"), np.array([0, 1]), np.array([[10.0 * k], [200.0]]), np.array([0.5, 0.5]))
                   for k in (1, 2)]
        for stamp, belief in zip((5, 6), beliefs):
            pub.publish(cv.belief_to_cloud(belief, stamp))
            assert spin_until(ex, lambda n=stamp - 4: all(len(g) == n for g in got))
        for k in range(2):
            assert got[0][k] is got[1][k] is got[2][k]  # one deserialization per belief
            back = cv.cloud_to_belief(got[0][k], ("a", "b"))
            assert cv.stamp_to_ns(got[0][k].header) == 5 + k
            np.testing.assert_allclose(back.poses, beliefs[k].poses, atol=1e-4)
        assert got[0][0] is not got[0][1]
        made[0].callback(b"\x00\x01\x00\x00garbage")  # what DDS would not deliver: logged and dropped
        assert len(got[0]) == 2
    finally:
        ex.shutdown()
        for n in (pub_node, *subs):
            n.destroy_node()
