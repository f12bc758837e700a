"""``belief_fusion``: the particle filter (core ``fusion``) fed by features and moves.

Subscribes ``avr/episode`` (a fresh particle set, seeded), ``avr/move`` and ``avr/features``; publishes
``avr/belief`` (in the object frame, ``avr_object``) and ``avr/class_probabilities`` with the features' stamp. The features of the episode's
first capture are fused without a move; any later capture needs the move with the same stamp (features
that arrive before their move wait for it, at most ``MAX_PENDING`` of them). Input that cannot be fused is
dropped and counted in ``dropped``: duplicates, stale captures (older than the last fused one), orphans
(features whose move never came, moves whose features never came) and refused messages (reported on
``avr/errors``).
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Vector3Stamped
from sensor_msgs.msg import Image

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.core.fusion import ParticleFilter

from .base import RecognitionNode, object_header
from .common import describe, precision_param

MAX_PENDING = 32  # features waiting for their move or episode start


class BeliefFusionNode(RecognitionNode):
    role = "belief_fusion"
    extra_params = (precision_param(),)
    announced_params = ("wire_precision",)

    def setup(self) -> None:
        self.filter: ParticleFilter | None = None
        self.last_stamp = -1
        self.moves: dict[int, np.ndarray] = {}
        self.pending: dict[int, Image] = {}  # features waiting, by stamp
        self.pub_belief = topics.create_publisher(self, topics.BELIEF)
        self.pub_probs = topics.create_publisher(self, topics.CLASS_PROBABILITIES)
        self.subs = [topics.create_subscription(self, topics.MOVE, self.on_move),
                     topics.create_subscription(self, topics.FEATURES, self.on_features)]

    def begin_episode(self, ep: cv.EpisodeStart) -> None:
        assert self.start_stamp is not None
        self.filter = None  # no filter, no fusion: the episode's captures wait (bounded) and are dropped
        self.filter = self.parts.make_filter(self.parts.episode_rngs(ep.seed)["fusion"])
        self.last_stamp = self.start_stamp - 1
        self.moves.clear()
        early, self.pending = self.pending, {}
        for stamp in sorted(early):
            if stamp >= self.start_stamp:
                self.on_features(early[stamp])
            else:
                self.errors.drop("stale", f"features for stamp {stamp} from before episode {ep.episode} dropped")

    def on_move(self, msg: Vector3Stamped) -> None:
        stamp = cv.stamp_to_ns(msg.header)
        if self.start_stamp is not None and self.start_stamp <= stamp <= self.last_stamp:
            self.errors.drop("stale", f"move for stamp {stamp} (last fused {self.last_stamp}) ignored")
            return
        if stamp in self.moves:
            self.errors.drop("duplicate", f"duplicate move for stamp {stamp} ignored")
            return
        try:
            move = self.parts.space.check_move(cv.msg_to_move(msg, self.parts.space.dims))
        except ValueError as err:  # ConversionError (the message) or the pose space's refusal (non-finite, too far)
            self.errors.report(msg.header, f"bad move: {err}")
            return
        self.moves[stamp] = move
        while len(self.moves) > MAX_PENDING:  # moves whose capture never came
            del self.moves[min(self.moves)]
            self.errors.drop("orphan", "a move whose features never came dropped")
        if stamp in self.pending:
            self.on_features(self.pending.pop(stamp))

    def _hold(self, stamp: int, msg: Image) -> None:
        if stamp in self.pending:
            self.errors.drop("duplicate", f"duplicate features for stamp {stamp} (still waiting) ignored")
            return
        self.pending[stamp] = msg
        while len(self.pending) > MAX_PENDING:
            dropped = min(self.pending)
            del self.pending[dropped]
            self.errors.drop("orphan", f"features for stamp {dropped} never matched an episode start or a move")

    def on_features(self, msg: Image) -> None:
        stamp = cv.stamp_to_ns(msg.header)
        if self.refused(stamp):
            return
        if self.start_stamp is None or stamp < self.start_stamp:
            self._hold(stamp, msg)  # the episode start may still be on its way
            return
        if stamp in self.seen:  # fused (or refused) already
            self.errors.drop("duplicate", f"duplicate features for stamp {stamp} ignored")
            return
        if stamp <= self.last_stamp:
            self.errors.drop("stale", f"stale features for stamp {stamp} (last fused {self.last_stamp}) ignored")
            return
        if stamp != self.start_stamp and stamp not in self.moves:
            self._hold(stamp, msg)  # wait for the move that produced this capture
            return
        self.seen.first_time(stamp)
        move = None if stamp == self.start_stamp else self.moves.pop(stamp)
        try:
            assert self.filter is not None  # set by the episode start that opened start_stamp
            observed = cv.msg_to_features(msg)
            lik = self.parts.likelihood
            self.filter.step(move, lambda classes, poses: lik.log_likelihood(observed, classes, poses))
            belief = self.filter.belief
            cloud = cv.belief_to_cloud(belief, object_header(msg.header), precision=self.params["wire_precision"])
            probs = cv.class_probabilities_to_msg(belief.class_names, belief.class_probabilities())
        except Exception as err:  # bad input (ConversionError, the core's ValueErrors) or anything unforeseen
            self.errors.report(msg.header, f"cannot fuse the features: {describe(err)}")
            return
        self.last_stamp = stamp
        for old in [s for s in self.pending if s <= stamp]:  # captures older than this one can never be fused now
            del self.pending[old]
            self.errors.drop("stale", f"features for stamp {old} (older than the fused {stamp}) dropped")
        for old in [s for s in self.moves if s <= stamp]:
            del self.moves[old]
        self.pub_belief.publish(cloud)
        self.pub_probs.publish(probs)


main = BeliefFusionNode.main  # the entry point (setup.py)

if __name__ == "__main__":
    main()
