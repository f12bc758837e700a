"""Frames as docs/graph.md documents them: belief, pose estimate, verdict and next move in the object frame,
image and features in the camera's optical frame."""
from __future__ import annotations

import time

import pytest
from rclpy.parameter import Parameter

from avr_interfaces import conversions as cv
from avr_interfaces import frames, topics
from avr_nodes.nodes.planner import PlannerNode, make_graph_nodes
from support.nodes_harness import FakeSimulator, spinning, synthetic_components
from support.reliability_harness import Probe

pytestmark = pytest.mark.ros


class OpticalSimulator(FakeSimulator):
    """The stand-in simulator with the real one's frames: image in the camera's optical frame, camera pose in the
    object frame (the stand-in copies the request's header into both)."""

    def _answer(self, image, header):
        stamp = cv.stamp_to_ns(header)
        self.pub_pose.publish(cv.viewpoint_to_pose_msg(self.env.true_pose, cv.make_header(stamp, frames.OBJECT),
                                                       radius=self.radius))
        self.pub_image.publish(cv.image_to_msg(image, cv.make_header(stamp, frames.CAMERA_OPTICAL)))


def test_every_message_of_an_episode_carries_its_documented_frame(ros_context):
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=OpticalSimulator)
    planner = PlannerNode(parts, context=ros_context, parameter_overrides=[Parameter("step_timeout", value=10.0)])
    watched = (topics.IMAGE, topics.FEATURES, topics.BELIEF, topics.POSE_ESTIMATE, topics.NEXT_MOVE,
               topics.TERMINATION, topics.CAMERA_POSE)
    probe = Probe(ros_context, watched=watched)
    with spinning(ros_context, [*nodes, planner, probe.node]):
        planner.wait_for_graph()
        deadline = time.monotonic() + 10
        while any(planner.count_subscribers(t.name) < 2 for t in watched) and time.monotonic() < deadline:
            time.sleep(0.05)
        res = planner.run_episode(0, 3)
        stamps = {s.stamp for s in res.steps}
        deadline = time.monotonic() + 10
        while len(probe.got[topics.TERMINATION.name]) < len(stamps) and time.monotonic() < deadline:
            time.sleep(0.05)
    assert len(res.steps) >= 2

    def frame_ids(t: topics.Topic) -> set[str]:
        msgs = probe.got[t.name]
        # every step's message (the next move of the last belief may still be on its way: no step waits for it)
        assert {cv.stamp_of(m) for m in msgs} >= (stamps - {res.steps[-1].stamp} if t is topics.NEXT_MOVE else stamps)
        if t is topics.TERMINATION:
            return {cv.Verdict.from_msg(m).header.frame_id for m in msgs}
        return {m.header.frame_id for m in msgs}

    for t in (topics.BELIEF, topics.POSE_ESTIMATE, topics.TERMINATION, topics.CAMERA_POSE, topics.NEXT_MOVE):
        assert frame_ids(t) == {frames.OBJECT}, t.name
    assert frame_ids(topics.NEXT_MOVE) == {frames.OBJECT}
    for t in (topics.IMAGE, topics.FEATURES):
        assert frame_ids(t) == {frames.CAMERA_OPTICAL}, t.name
    for t in watched:
        assert t.frame_id in ("", *frame_ids(t)), t.name  # the topic table says the same
