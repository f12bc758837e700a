"""``termination``: belief -> stop or go on (core ``termination``), and the pose estimate.

Subscribes ``avr/episode`` (resets the step counter) and ``avr/belief``; publishes ``avr/termination``
(JSON verdict) and ``avr/pose_estimate`` (object frame) with the belief's stamp.
"""
from __future__ import annotations

from sensor_msgs.msg import PointCloud2

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.core.fusion import pose_estimates

from .base import RecognitionNode, object_header
from .common import admit, cloud_belief, describe


class TerminationNode(RecognitionNode):
    role = "termination"

    def setup(self) -> None:
        self.t = 0
        self.pub_verdict = topics.create_publisher(self, topics.TERMINATION)
        self.pub_pose = topics.create_publisher(self, topics.POSE_ESTIMATE)
        self.sub = topics.create_subscription(self, topics.BELIEF, self.on_belief)

    def begin_episode(self, ep: cv.EpisodeStart) -> None:
        self.t = 0  # views fused in this episode

    def on_belief(self, msg: PointCloud2) -> None:
        if not admit("belief", cv.stamp_to_ns(msg.header), self.start_stamp, self.seen, self.errors):
            return
        try:
            belief = cloud_belief(self.parts, msg)
            t = self.t + 1
            d = self.parts.termination.check(belief, t)
            pose = pose_estimates(belief, d.top_class)
            header = object_header(msg.header)
            verdict = cv.Verdict(bool(d.done), d.reason, self.parts.class_names[d.top_class], int(d.top_class),
                                 float(d.certainty), t, header).to_msg()
            pose_msg = cv.viewpoint_to_pose_msg(pose, header, radius=self.parts.view_radius)
        except Exception as err:  # bad input (ConversionError, the core's ValueErrors) or anything unforeseen
            self.errors.report(msg.header, f"cannot check termination: {describe(err)}")
            return
        self.t = t
        self.pub_pose.publish(pose_msg)
        self.pub_verdict.publish(verdict)


main = TerminationNode.main  # the entry point (setup.py)

if __name__ == "__main__":
    main()
