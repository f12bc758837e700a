"""``termination``: belief -> stop or go on (core ``termination``), and the pose estimate.

Subscribes ``avr/episode`` (resets the step counter) and ``avr/belief``; publishes ``avr/termination``
(JSON verdict) and ``avr/pose_estimate`` with the belief's stamp.
"""
from __future__ import annotations

from typing import Any

from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.core.fusion import pose_estimates

from . import components
from .common import (
    ErrorReporter,
    StampBook,
    admit,
    cloud_belief,
    declare,
    describe,
    read_episode_start,
    run_single,
    scenario_param,
)


class TerminationNode(Node):
    def __init__(self, parts: components.Components | None = None, **node_kwargs: Any) -> None:
        super().__init__("termination", **node_kwargs)
        self.params = declare(self, [scenario_param()])
        self.parts = parts if parts is not None else components.load(self.params["scenario"])
        self.errors = ErrorReporter(self)
        self.start_stamp: int | None = None
        self.t = 0
        self.seen = StampBook()
        self.pub_verdict = topics.create_publisher(self, topics.TERMINATION)
        self.pub_pose = topics.create_publisher(self, topics.POSE_ESTIMATE)
        self.subs = [topics.create_subscription(self, topics.EPISODE, self.on_episode),
                     topics.create_subscription(self, topics.BELIEF, self.on_belief)]

    def on_episode(self, msg: String) -> None:
        ep = read_episode_start(msg, self.errors)
        if ep is None:
            return
        self.start_stamp = cv.stamp_to_ns(ep.header)
        self.t = 0  # views fused in this episode
        self.seen.clear()

    def on_belief(self, msg: PointCloud2) -> None:
        if not admit("belief", cv.stamp_to_ns(msg.header), self.start_stamp, self.seen, self.errors):
            return
        try:
            belief = cloud_belief(self.parts, msg)
            t = self.t + 1
            d = self.parts.termination.check(belief, t)
            pose = pose_estimates(belief, d.top_class)
            verdict = cv.Verdict(bool(d.done), d.reason, self.parts.class_names[d.top_class], int(d.top_class),
                                 float(d.certainty), t, msg.header).to_msg()
            pose_msg = cv.viewpoint_to_pose_msg(pose, msg.header, radius=self.parts.view_radius)
        except Exception as err:  # bad input (ConversionError, the core's ValueErrors) or anything unforeseen
            self.errors.report(msg.header, f"cannot check termination: {describe(err)}")
            return
        self.t = t
        self.pub_pose.publish(pose_msg)
        self.pub_verdict.publish(verdict)


def main(args: list[str] | None = None) -> None:
    run_single(TerminationNode, args)


if __name__ == "__main__":
    main()
