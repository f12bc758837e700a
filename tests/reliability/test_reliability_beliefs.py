"""Reliability: bad features into belief_fusion, bad beliefs into termination and viewpoint_policy.

Own rclpy.Context per test, the synthetic scenario of support.nodes_harness (3 classes, 16x16 PCA model).
A bad message is refused with an error on ``avr/errors`` naming the field; a good message afterwards is
still handled.
"""
from __future__ import annotations

import numpy as np
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import PointField

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.core.types import Belief
from avr_nodes.nodes.belief_fusion import BeliefFusionNode
from avr_nodes.nodes.termination import TerminationNode
from avr_nodes.nodes.viewpoint_policy import ViewpointPolicyNode
from support.nodes_harness import CLASSES, SPACE, render, synthetic_components
from support.reliability_harness import (
    START,
    ask_for,
    belief_cloud,
    bench,
    dropped,
    episode_msg,
    features_msg,
    header,
    move_msg,
    raw_belief_cloud,
    uniform_belief,
)

pytestmark = pytest.mark.ros

# --------------------------------------------------------------------------------------------- belief_fusion
@pytest.fixture
def fusion(ros_context):
    parts = synthetic_components()
    node = BeliefFusionNode(parts, context=ros_context)
    with bench(ros_context, node, (topics.EPISODE, topics.MOVE, topics.FEATURES),
               (topics.BELIEF, topics.ERRORS)) as b:
        b.parts = parts
        p = b.probe
        p.publish(topics.EPISODE, episode_msg(START, seed=3))
        p.publish(topics.FEATURES, features_msg(parts, START))
        assert b.spin_until(lambda: START in p.stamps(topics.BELIEF))
        yield b


def _poison(msg, value: float, index: int = 2):
    values = np.frombuffer(bytes(msg.data), dtype="<f8").copy()
    values[index] = value
    msg.data = values.tobytes()
    return msg


def _fuse_good(b, stamp: int) -> None:
    p = b.probe
    p.publish(topics.MOVE, move_msg(stamp))
    p.publish(topics.FEATURES, features_msg(b.parts, stamp, pose=60.0))
    assert b.spin_until(lambda: stamp in p.stamps(topics.BELIEF))


@pytest.mark.parametrize("value", [float("nan"), float("inf"), float("-inf")])
def test_non_finite_features_are_refused_and_fusion_goes_on(fusion, value):
    p = fusion.probe
    p.publish(topics.MOVE, move_msg(START + 1))
    p.publish(topics.FEATURES, _poison(features_msg(fusion.parts, START + 1), value))
    assert fusion.spin_until(lambda: p.error_for(START + 1) is not None)
    err = p.error_for(START + 1)
    assert err.node == "belief_fusion" and "finite" in err.message, err.message
    _fuse_good(fusion, START + 2)
    assert START + 1 not in p.stamps(topics.BELIEF)
    b = cv.cloud_to_belief(p.got[topics.BELIEF.name][-1], CLASSES)
    assert np.all(np.isfinite(b.weights)) and abs(b.weights.sum() - 1) < 1e-9


def test_features_of_the_wrong_length_are_refused(fusion):
    p = fusion.probe
    p.publish(topics.MOVE, move_msg(START + 1))
    p.publish(topics.FEATURES, cv.features_to_msg(np.ones(11), header(START + 1), precision="float64"))
    assert fusion.spin_until(lambda: p.error_for(START + 1) is not None)
    assert "cannot fuse" in p.error_for(START + 1).message
    _fuse_good(fusion, START + 2)


def test_features_with_a_wrong_encoding_are_refused(fusion):
    p = fusion.probe
    p.publish(topics.MOVE, move_msg(START + 1))
    bad = features_msg(fusion.parts, START + 1)
    bad.encoding = "mono8"
    p.publish(topics.FEATURES, bad)
    assert fusion.spin_until(lambda: p.error_for(START + 1) is not None)
    assert "encoding" in p.error_for(START + 1).message and "64FC1" in p.error_for(START + 1).message
    _fuse_good(fusion, START + 2)


# --------------------------------------------------------------------------------------------- termination, policy
def _termination(ctx):
    return TerminationNode(synthetic_components(), context=ctx)


def _policy(ctx):
    return ViewpointPolicyNode(synthetic_components(), context=ctx, parameter_overrides=[Parameter("policy", value="random")])


CONSUMERS = {"termination": (_termination, topics.TERMINATION), "viewpoint_policy": (_policy, topics.NEXT_MOVE)}


@pytest.fixture(params=sorted(CONSUMERS))
def consumer(request, ros_context):
    make, answer = CONSUMERS[request.param]
    asks = request.param == "termination"  # termination counts only captures asked for (the moves' stamps)
    inputs = (topics.EPISODE, topics.BELIEF) + ((topics.MOVE,) if asks else ())
    with bench(ros_context, make(ros_context), inputs, (answer, topics.ERRORS)) as b:
        b.answer = answer
        b.probe.publish(topics.EPISODE, episode_msg(START, seed=1))
        good = uniform_belief(CLASSES, SPACE)
        b.probe.publish(topics.BELIEF, belief_cloud(good, START))
        assert b.spin_until(lambda: START in b.probe.stamps(answer))
        if asks:
            ask_for(b, range(START + 1, START + 6))
        yield b


def _refused(b, cloud, stamp: int, *words: str) -> str:
    p = b.probe
    p.publish(topics.BELIEF, cloud)
    p.publish(topics.BELIEF, belief_cloud(uniform_belief(CLASSES, SPACE), stamp + 1))
    assert b.spin_until(lambda: p.error_for(stamp) is not None and stamp + 1 in p.stamps(b.answer))
    assert stamp not in p.stamps(b.answer)
    err = p.error_for(stamp)
    assert err.node == b.node.get_name()
    for w in words:
        assert w in err.message, err.message
    return err.message


def _belief(weights=None, classes=None) -> Belief:
    b = uniform_belief(CLASSES, SPACE)
    if weights is not None:
        b.weights = np.asarray(weights, np.float64)
    if classes is not None:
        b.classes = np.asarray(classes, np.int64)
    return b


def test_negative_weights_are_refused(consumer):
    w = np.full(180, 1.0 / 180)
    w[0], w[1] = -0.5, w[1] + 0.5  # still sums to 1
    _refused(consumer, raw_belief_cloud(_belief(weights=w), START + 1), START + 1, "weight", "non-negative")


def test_weights_not_summing_to_one_are_refused(consumer):
    w = np.full(180, 0.5 / 180)
    _refused(consumer, raw_belief_cloud(_belief(weights=w), START + 1), START + 1, "weight", "sum to 1", "0.5")


def test_non_finite_weights_are_refused(consumer):
    w = np.full(180, 1.0 / 180)
    w[7] = np.nan
    _refused(consumer, raw_belief_cloud(_belief(weights=w), START + 1), START + 1, "weight", "finite")


def test_a_belief_for_unknown_classes_is_refused(consumer):
    """Class index 4 in a 3-class scenario (a belief of another object set)."""
    classes = np.repeat(np.arange(3), 60)
    classes[:10] = 4
    _refused(consumer, raw_belief_cloud(_belief(classes=classes), START + 1), START + 1, "class", "[0, 3)",
             "stripes_a")


@pytest.mark.parametrize("defect", ["missing_weight", "int_class", "offset_past_point_step", "overlap", "row_step",
                                    "short_data", "big_endian", "no_points"])
def test_wrong_pointcloud2_field_layout_is_refused(consumer, defect):
    cloud = belief_cloud(uniform_belief(CLASSES, SPACE), START + 1)
    by_name = {f.name: f for f in cloud.fields}
    word = {"missing_weight": "weight", "int_class": "fields.class", "offset_past_point_step": "point_step",
            "overlap": "fields", "row_step": "row_step", "short_data": "data", "big_endian": "big-endian",
            "no_points": "no points"}[defect]
    if defect == "missing_weight":
        cloud.fields = [f for f in cloud.fields if f.name != "weight"]
    elif defect == "int_class":
        by_name["class"].datatype = PointField.INT32
    elif defect == "offset_past_point_step":
        by_name["weight"].offset = cloud.point_step - 2
    elif defect == "overlap":
        by_name["azimuth"].offset = by_name["class"].offset + 2
    elif defect == "row_step":
        cloud.row_step = cloud.row_step - 1
    elif defect == "short_data":
        cloud.data = bytes(cloud.data)[: -cloud.point_step]
    elif defect == "big_endian":
        cloud.is_bigendian = True
    else:
        cloud.width = 0
        cloud.row_step = 0
        cloud.data = b""
    _refused(consumer, cloud, START + 1, word)


def test_a_belief_before_any_episode_is_dropped(ros_context):
    with bench(ros_context, _termination(ros_context), (topics.EPISODE, topics.BELIEF),
               (topics.TERMINATION, topics.ERRORS)) as b:
        p = b.probe
        p.publish(topics.BELIEF, belief_cloud(uniform_belief(CLASSES, SPACE), 5))  # no episode yet
        p.publish(topics.EPISODE, episode_msg(START))
        p.publish(topics.BELIEF, belief_cloud(uniform_belief(CLASSES, SPACE), START))
        assert b.spin_until(lambda: START in p.stamps(topics.TERMINATION))
        assert 5 not in p.stamps(topics.TERMINATION)
        verdict = cv.Verdict.from_msg(p.got[topics.TERMINATION.name][-1])
        assert verdict.t == 1 and not verdict.done  # the dropped belief did not count as a view
        assert dict(b.node.dropped) == {"before_episode": 1}


def test_refused_beliefs_are_counted(consumer):
    w = np.full(180, 0.5 / 180)
    _refused(consumer, raw_belief_cloud(_belief(weights=w), START + 1), START + 1, "weight")
    consumer.probe.publish(topics.BELIEF, belief_cloud(uniform_belief(CLASSES, SPACE), START))  # a duplicate
    assert consumer.spin_until(lambda: dropped(consumer.node) == 2)
    assert dict(consumer.node.dropped) == {"refused": 1, "duplicate": 1}


def test_refused_features_are_counted(fusion):
    p = fusion.probe
    p.publish(topics.MOVE, move_msg(START + 1))
    p.publish(topics.FEATURES, _poison(features_msg(fusion.parts, START + 1), float("nan")))
    assert fusion.spin_until(lambda: p.error_for(START + 1) is not None)
    bad_move = move_msg(START + 2)
    bad_move.vector.z = 1.0
    p.publish(topics.MOVE, bad_move)
    assert fusion.spin_until(lambda: p.error_for(START + 2) is not None)
    assert "vector.z" in p.error_for(START + 2).message
    assert dropped(fusion.node) == 2 and fusion.node.dropped["refused"] == 2


@pytest.mark.parametrize("payload", ['{"header": {"stamp": {"sec": 0, "nanosec": 5}}, "episode": 1, "seed": -3, '
                                     '"mode": "recognize"}', "[1, 2]", "{not json",
                                     '{"header": {"stamp": {"sec": 2147483648, "nanosec": 0}}, "episode": 1, '
                                     '"seed": 3, "mode": "recognize"}'])
def test_a_bad_episode_start_keeps_the_running_episode(consumer, payload):
    """An unreadable episode start (also one stamped beyond builtin_interfaces/Time, which would hold every later
    capture back as 'before the episode') is refused (error with an empty stamp) and does not reset the node."""
    from std_msgs.msg import String

    p = consumer.probe
    p.publish(topics.EPISODE, String(data=payload))
    assert consumer.spin_until(lambda: any(e.node == consumer.node.get_name() for e in p.errors()))
    err = next(e for e in p.errors() if e.node == consumer.node.get_name())
    assert cv.stamp_to_ns(err.header) == 0 and "bad episode start" in err.message
    p.publish(topics.BELIEF, belief_cloud(uniform_belief(CLASSES, SPACE), START + 1))
    assert consumer.spin_until(lambda: START + 1 in p.stamps(consumer.answer))
    if consumer.node.get_name() == "termination":  # the episode went on: second view of the same episode
        assert cv.Verdict.from_msg(p.got[topics.TERMINATION.name][-1]).t == 2
    assert consumer.node.dropped["refused"] == 1


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # the distances overflow to inf: intended
def test_extreme_but_finite_features_keep_the_prior(fusion):
    """Features so far from the model (1e300) that every particle's likelihood is zero: the update is skipped
    (the prior weights are kept), the belief stays valid."""
    p = fusion.probe
    p.publish(topics.MOVE, move_msg(START + 1))
    p.publish(topics.FEATURES, cv.features_to_msg(np.full(6, 1e300), header(START + 1), precision="float64"))
    assert fusion.spin_until(lambda: START + 1 in p.stamps(topics.BELIEF) or p.error_for(START + 1) is not None)
    assert START + 1 in p.stamps(topics.BELIEF), p.errors()
    b = cv.cloud_to_belief(p.got[topics.BELIEF.name][-1], CLASSES)
    assert np.all(np.isfinite(b.weights)) and abs(b.weights.sum() - 1) < 1e-9
    assert fusion.node.filter.last_update_informative is False
    _fuse_good(fusion, START + 2)


# --------------------------------------------------------------------------------------------- unforeseen core errors
def _break(parts, node_name: str):
    """Make the core object a node calls raise a RuntimeError (a core defect or an unforeseen input)."""
    def boom(*args, **kwargs):
        raise RuntimeError("injected core failure")

    if node_name == "feature_extractor":
        parts.extractor = type("Broken", (), {"observe": staticmethod(boom)})()
    elif node_name == "belief_fusion":
        parts.likelihood = type("Broken", (), {"log_likelihood": staticmethod(boom)})()
    elif node_name == "termination":
        parts.termination = type("Broken", (), {"check": staticmethod(boom), "t_max": 5})()
    else:
        parts.make_policy = lambda name: type("Broken", (), {"select": staticmethod(boom)})()
    return parts


@pytest.mark.parametrize("node_name", ["feature_extractor", "belief_fusion", "termination", "viewpoint_policy"])
def test_an_unforeseen_core_error_is_reported_not_fatal(ros_context, node_name):
    from avr_nodes.nodes.feature_extractor import FeatureExtractorNode

    parts = _break(synthetic_components(), node_name)
    make = {"feature_extractor": FeatureExtractorNode, "belief_fusion": BeliefFusionNode,
            "termination": TerminationNode, "viewpoint_policy": ViewpointPolicyNode}[node_name]
    overrides = [Parameter("policy", value="random")] if node_name == "viewpoint_policy" else []
    node = make(parts, context=ros_context, parameter_overrides=overrides)
    inputs = {"feature_extractor": (topics.IMAGE,), "belief_fusion": (topics.EPISODE, topics.MOVE, topics.FEATURES),
              "termination": (topics.EPISODE, topics.MOVE, topics.BELIEF)}.get(node_name, (topics.EPISODE, topics.BELIEF))
    with bench(ros_context, node, inputs, (topics.ERRORS,)) as b:
        p = b.probe
        if node_name != "feature_extractor":
            p.publish(topics.EPISODE, episode_msg(START))
        for stamp in (START, START + 1):  # the node is still there for the second one
            if node_name == "feature_extractor":
                p.publish(topics.IMAGE, cv.image_to_msg(render(CLASSES[0], np.array([0.0])), header(stamp)))
            elif node_name == "belief_fusion":
                if stamp > START:
                    p.publish(topics.MOVE, move_msg(stamp))
                p.publish(topics.FEATURES, features_msg(synthetic_components(), stamp))
            else:
                if node_name == "termination" and stamp > START:
                    p.publish(topics.MOVE, move_msg(stamp))
                p.publish(topics.BELIEF, belief_cloud(uniform_belief(CLASSES, SPACE), stamp))
            assert b.spin_until(lambda s=stamp: p.error_for(s) is not None)
            assert "RuntimeError: injected core failure" in p.error_for(stamp).message
        assert node.dropped["refused"] == 2
