"""``viewpoint_policy``: belief -> the next camera move (core ``policy``).

Subscribes ``avr/episode`` (seeds the generator; a ``train`` episode uses random moves) and
``avr/belief``; publishes ``avr/next_move`` (object frame) stamped with the belief's stamp.
"""
from __future__ import annotations

import numpy as np
from sensor_msgs.msg import PointCloud2

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.core.policy import POLICY_NAMES, Policy

from .base import RecognitionNode, object_header
from .common import Param, admit, cloud_belief


class ViewpointPolicyNode(RecognitionNode):
    role = "viewpoint_policy"
    extra_params = (Param("policy", "rl", "viewpoint selection in recognize episodes: rl (the learned kernel-Q "
                          "policy), random, info_gain (one-step information gain)", choices=POLICY_NAMES),)
    announced_params = ("policy",)

    def setup(self) -> None:
        self.policies: dict[str, Policy] = {}
        self.policy_name = self.params["policy"]
        self.policy(self.policy_name)  # fail at start-up (e.g. no experience base for rl), not mid-episode
        self.rng: np.random.Generator | None = None
        self.pub = topics.create_publisher(self, topics.NEXT_MOVE)
        self.sub = topics.create_subscription(self, topics.BELIEF, self.on_belief)

    def policy(self, name: str) -> Policy:
        if name not in self.policies:
            self.policies[name] = self.parts.make_policy(name)
        return self.policies[name]

    def begin_episode(self, ep: cv.EpisodeStart) -> None:
        self.rng = self.parts.episode_rngs(ep.seed)["policy"]
        self.policy_name = "random" if ep.mode == "train" else self.params["policy"]

    def on_belief(self, msg: PointCloud2) -> None:
        if not admit("belief", cv.stamp_to_ns(msg.header), self.start_stamp, self.seen, self.errors):
            return
        out = self.attempt(msg.header, "choose the next move", lambda: cv.move_to_msg(
            self.policy(self.policy_name).select(cloud_belief(self.parts, msg), self.rng), object_header(msg.header)))
        if out is not None:
            self.pub.publish(out)


main = ViewpointPolicyNode.main  # the entry point (setup.py)

if __name__ == "__main__":
    main()
