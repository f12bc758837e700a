"""``termination``: belief -> stop or go on (core ``termination``), and the pose estimate.

Subscribes ``avr/episode`` (resets the step counter), ``avr/move`` (the stamps of the episode's later captures)
and ``avr/belief``; publishes ``avr/termination`` (JSON verdict) and ``avr/pose_estimate`` (object frame) with
the belief's stamp.

A view is counted only for a belief of a capture the planner asked for: the episode start's stamp or the
stamp of one of the episode's moves (:class:`~avr_nodes.nodes.inbox.Solicited`). A belief of any other stamp
is held (bounded) until its move arrives (the two come from different publishers, in no fixed order); once a
later capture is checked, or the episode ends, a held belief nobody asked for is refused (an error on
``avr/errors`` naming its stamp) and never counted, so ``t`` of a verdict is the planner's number of views.
"""
from __future__ import annotations

from geometry_msgs.msg import Vector3Stamped
from sensor_msgs.msg import PointCloud2

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.core.fusion import pose_estimates

from .base import RecognitionNode, object_header
from .common import admit, cloud_belief, describe
from .inbox import Solicited


class TerminationNode(RecognitionNode):
    role = "termination"

    def setup(self) -> None:
        self.t = 0
        self.asked: Solicited[PointCloud2] = Solicited()
        self.pub_verdict = topics.create_publisher(self, topics.TERMINATION)
        self.pub_pose = topics.create_publisher(self, topics.POSE_ESTIMATE)
        self.sub_move = topics.create_subscription(self, topics.MOVE, self.on_move)
        self.sub = topics.create_subscription(self, topics.BELIEF, self.on_belief)

    def begin_episode(self, ep: cv.EpisodeStart) -> None:
        self.t = 0  # views fused in this episode
        self._refuse_unsolicited(self.asked.open(cv.stamp_to_ns(ep.header)))

    def on_move(self, msg: Vector3Stamped) -> None:
        held = self.asked.ask(cv.stamp_to_ns(msg.header))
        if held is not None:
            self._check(held)

    def on_belief(self, msg: PointCloud2) -> None:
        stamp = cv.stamp_to_ns(msg.header)
        if self.start_stamp is not None and stamp > self.start_stamp and not self.asked.asked(stamp):
            self._refuse_unsolicited(self.asked.hold(stamp, msg))  # its move may still come
            return
        self._check(msg)

    def _refuse_unsolicited(self, beliefs: list[PointCloud2]) -> None:
        for msg in beliefs:
            self.errors.report(msg.header, f"unsolicited belief on '{topics.BELIEF.name}' (stamp "
                               f"{cv.stamp_to_ns(msg.header)}) refused: no reset or move of this episode has that "
                               f"stamp; not counted as a view", kind="unsolicited")

    def _check(self, msg: PointCloud2) -> None:
        stamp = cv.stamp_to_ns(msg.header)
        if not admit("belief", stamp, self.start_stamp, self.seen, self.errors):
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
        self._refuse_unsolicited(self.asked.checked(stamp))


main = TerminationNode.main  # the entry point (setup.py)

if __name__ == "__main__":
    main()
