"""Fuzzing every node callback with generated messages (issue 20): no exception escapes a callback.

The nodes are built in-process with a fresh rclpy.Context per test (``ros_context``); their subscription
callbacks (found through ``node.subscriptions``, so a new one is fuzzed too) are called directly with
messages of ``support.fuzz_messages``: no DDS on the way. Each generated sequence opens an episode with a
valid episode start most of the time, so the messages reach the fusion, the termination check, the policy,
the planner's decoders and the simulator. After the fuzzing each node still answers valid input.

Besides "nothing escapes": a feature vector is only ever fused when it has the model's length (a multiple
of it was fused without error before; now it is refused naming 'features' and both lengths).
"""
from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message

from avr_interfaces import conversions as cv
from avr_interfaces import payloads
from avr_nodes.core.likelihood import GaussianLikelihood
from avr_nodes.core.model_build import build_model
from support import fuzz_messages as fm
from support import nodes_harness as nh

pytestmark = pytest.mark.ros

EXAMPLES = 120  # x PER_EXAMPLE messages per node (the conversions file covers 2000 per input type)
FEATURES = 6
START = 10**12


@pytest.fixture(scope="module")
def gaussian_parts():
    """The synthetic scenario with the Gaussian likelihood (Eq. 6), whose shift search let a vector of any
    multiple of the model's length through."""
    model = build_model(nh.render, nh.CLASSES, nh.SPACE, np.arange(0.0, 360.0, 30.0), extractor="pca",
                        n_components=FEATURES, n_noisy=4, covariance="full", rng=0, progress=False)
    return dataclasses.replace(nh.synthetic_components(n_particles=60), extractor=model.extractor,
                               likelihood=GaussianLikelihood(model))


def _callbacks(node) -> dict[str, Callable[[Any], None]]:
    return {s.topic_name.lstrip("/"): s.callback for s in node.subscriptions}


def _valid_payloads(node, stamp: int) -> dict[str, dict]:
    header = cv.make_header(stamp)
    info = getattr(node, "node_info", None)
    prints = {info.role: info.fingerprint} if info is not None else {}
    out = {"avr/episode": payloads.EpisodeStart(1, 7, "recognize", header, "", prints),
           "avr/sim/reset": payloads.ResetRequest(node.sim.class_names[0] if hasattr(node, "sim") else nh.CLASSES[0],
                                                  np.array([20.0]), 3, header),
           "avr/termination": payloads.Verdict(False, "", nh.CLASSES[0], 0, 0.5, 1, header),
           "avr/errors": payloads.NodeError("belief_fusion", "cannot fuse", header),
           "avr/sim/status": payloads.Status("error", "no", header, {"request": "move"}),
           "avr/node_info": payloads.NodeInfo("termination", "termination", "cups", "f", {"t_max": 5}),
           "avr/travel": payloads.TravelReport(0.7, 0.35, header)}
    return {k: json.loads(v.to_msg().data) for k, v in out.items()}


def _message(topic: str, msg_type: type, rng: np.random.Generator, node, stamp: int):
    if msg_type.__name__ == "String":
        return fm.make_string(rng, _valid_payloads(node, stamp).get(topic), stamp)
    if msg_type.__name__ == "Image":
        msg = fm.make_image(rng, valid_features=FEATURES if topic == "avr/features" else 0)
        ns = stamp if rng.random() < 0.8 else int(rng.integers(0, 2**40))
        msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 10**9, ns % 10**9
        return msg
    if msg_type.__name__ == "PointCloud2":
        return fm.make_cloud(rng, dims=1 if rng.random() < 0.9 else 2, stamp=stamp)
    if msg_type.__name__ == "Vector3Stamped":
        return fm.make_move(rng, stamp)
    if msg_type.__name__ == "PoseStamped":
        msg = fm.make_pose(rng)
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp // 10**9, stamp % 10**9
        return msg
    raise AssertionError(f"no generator for {msg_type.__name__} on {topic}: add one to support.fuzz_messages")


def fuzz(node, before: Callable[[int], None] | None = None, examples: int = EXAMPLES) -> None:
    """Call every subscription callback of ``node`` with generated messages; any exception fails the test."""
    callbacks = _callbacks(node)
    types = {s.topic_name.lstrip("/"): s.msg_type for s in node.subscriptions}
    raw = {s.topic_name.lstrip("/") for s in node.subscriptions if s.raw}  # they get serialized bytes
    topics = sorted(callbacks)

    examples_run = [0]

    @fm.fuzz_settings(examples)
    @given(fm.SEEDS)
    def run(seed):
        rng = np.random.default_rng(seed)
        # each example's episode starts after the last one's (an older episode start is refused as stale, so
        # random stamps would open almost no episode), its messages around that stamp
        examples_run[0] += 1
        stamp = START + (examples_run[0] * 10**6 + int(rng.integers(0, 10**5))) * 1000
        if before is not None:
            before(stamp)
        if "avr/episode" in callbacks and rng.random() < 0.8:
            callbacks["avr/episode"](cv.EpisodeStart(1, int(rng.integers(0, 99)), "recognize", cv.make_header(stamp),
                                                     "", {node.node_info.role: node.node_info.fingerprint}).to_msg())
        for _ in range(fm.PER_EXAMPLE):
            topic = topics[int(rng.integers(len(topics)))]
            step = stamp + int(rng.integers(-2, 4)) * 1000
            msg = _message(topic, types[topic], rng, node, max(step, 0))
            if topic in raw:  # the serialized message, or (one in five) bytes of any kind
                msg = serialize_message(msg) if rng.random() < 0.8 else rng.bytes(int(rng.integers(0, 40)))
            callbacks[topic](msg)

    run()


def _published(pub) -> list:
    sent: list = []
    original = pub.publish
    pub.publish = lambda msg: (sent.append(msg), original(msg))
    return sent


def test_fuzz_feature_extractor_callbacks(ros_context):
    from avr_nodes.nodes.feature_extractor import FeatureExtractorNode

    node = FeatureExtractorNode(nh.synthetic_components(), context=ros_context)
    try:
        fuzz(node)
        out = _published(node.pub)
        node.on_image(cv.image_to_msg(nh.render(nh.CLASSES[0], np.array([10.0])), 3 * START))
        assert len(out) == 1
    finally:
        node.destroy_node()


def test_fuzz_belief_fusion_callbacks_and_only_model_length_features_are_fused(ros_context, gaussian_parts):
    from avr_nodes.nodes.belief_fusion import BeliefFusionNode

    node = BeliefFusionNode(gaussian_parts, context=ros_context)
    fused: list[tuple[int, ...]] = []
    lik = gaussian_parts.likelihood
    original = type(lik).log_likelihood

    def recording(features, classes, poses):
        value = original(lik, features, classes, poses)
        fused.append(np.shape(features))
        return value

    lik.log_likelihood = recording
    try:
        fuzz(node)
        assert fused and set(fused) == {(FEATURES,)}, f"fused feature shapes {sorted(set(fused))}"
        assert node.dropped["refused"] > 0
        out = _published(node.pub_belief)
        stamp = 3 * START
        node.on_episode(cv.EpisodeStart(2, 1, "recognize", cv.make_header(stamp)).to_msg())
        node.on_features(cv.features_to_msg(lik.model.features[0, 0], stamp, precision="float64"))
        assert len(out) == 1
    finally:
        del lik.log_likelihood
        node.destroy_node()


def test_a_feature_vector_of_twice_the_models_length_is_refused_naming_both_lengths(ros_context, gaussian_parts):
    from avr_nodes.nodes.belief_fusion import BeliefFusionNode

    node = BeliefFusionNode(gaussian_parts, context=ros_context)
    errors = _published(node.errors.publisher)
    try:
        node.on_episode(cv.EpisodeStart(0, 1, "recognize", cv.make_header(START)).to_msg())
        node.on_features(cv.features_to_msg(np.ones(2 * FEATURES), START, precision="float64"))
        [err] = [payloads.NodeError.from_msg(e) for e in errors]
        assert f"features: {2 * FEATURES} values" in err.message and f"the model has {FEATURES}" in err.message
    finally:
        node.destroy_node()


@pytest.mark.parametrize("role", ["termination", "viewpoint_policy"])
def test_fuzz_belief_consumer_callbacks(ros_context, role):
    from avr_nodes.nodes.termination import TerminationNode
    from avr_nodes.nodes.viewpoint_policy import ViewpointPolicyNode

    if role == "termination":
        node = TerminationNode(nh.synthetic_components(), context=ros_context)
        pub = node.pub_verdict
    else:
        node = ViewpointPolicyNode(nh.synthetic_components(), context=ros_context,
                                   parameter_overrides=[Parameter("policy", value="random")])
        pub = node.pub
    try:
        fuzz(node)
        out = _published(pub)
        stamp = 3 * START
        node.on_episode(cv.EpisodeStart(2, 1, "recognize", cv.make_header(stamp), "",
                                        {role: node.node_info.fingerprint}).to_msg())
        node.on_belief(fm.valid_cloud(np.random.default_rng(0), stamp=stamp))
        assert len(out) == 1
    finally:
        node.destroy_node()


def test_fuzz_planner_callbacks(ros_context):
    from avr_nodes.nodes.planner.coordinator import PlannerNode

    node = PlannerNode(nh.synthetic_components(), context=ros_context)
    try:
        fuzz(node, before=node.inbox.open)  # a step open at the stamp: its answers get decoded
    finally:
        node.destroy_node()


@pytest.mark.sim
def test_fuzz_simulator_callbacks(ros_context, tmp_path, monkeypatch):
    pytest.importorskip("pybullet")
    from avr_sim.sim_node import SimulatorNode

    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path))
    node = SimulatorNode(context=ros_context, parameter_overrides=[
        Parameter(k, value=v) for k, v in dict(dims=1, width=16, height=16).items()])
    try:
        fuzz(node, examples=EXAMPLES // 2)  # every valid request renders
        out = _published(node.pub_image)
        node.on_reset(payloads.ResetRequest(node.sim.class_names[0], np.array([30.0]), 1,
                                            cv.make_header(3 * START)).to_msg())
        assert len(out) == 1
    finally:
        node.destroy_node()
