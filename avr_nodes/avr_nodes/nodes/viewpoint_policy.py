"""``viewpoint_policy``: belief -> the next camera move (core ``policy``).

Subscribes ``avr/episode`` (seeds the generator; a ``train`` episode uses random moves), ``avr/belief`` and
``avr/allowed_moves``; publishes ``avr/next_move`` (object frame) stamped with the belief's stamp.

Reachable views: the capture's producer (the simulator with view limits, the viewpoint_driver of an arm without a
turntable) publishes the allowed moves of each capture before its image, with the capture's stamp. The node keeps
them by stamp and passes the set of a belief's stamp to the policy (``select(belief, rng, allowed=...)``), so the
move it proposes is one of the set. When the views are limited (the scenario's ``view_azimuth_sectors`` /
``view_elevation_band``, or a set already received in this episode) and a belief's set has not arrived yet, the
belief is held until it arrives, at most ``allowed_moves_timeout_s``; then the node reports on ``avr/errors`` that
the set is missing and proposes no move for that belief.
"""
from __future__ import annotations

import dataclasses
import time
from collections import OrderedDict
from typing import TYPE_CHECKING

import numpy as np
from geometry_msgs.msg import Vector3Stamped
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.core.policy import POLICY_NAMES, Policy, policy_names
from avr_nodes.core.views import MoveSet

from .base import RecognitionNode, object_header
from .common import Param, admit, cloud_belief

if TYPE_CHECKING:
    from rclpy.timer import Timer

#: how many captures' allowed moves the node keeps (the newest)
KEPT_SETS = 256
#: how often held beliefs are checked against their timeout, seconds
HOLD_CHECK_S = 0.05


class ViewpointPolicyNode(RecognitionNode):
    role = "viewpoint_policy"
    extra_params = (Param("policy", "rl", "viewpoint selection in recognize episodes: rl (the learned kernel-Q "
                          "policy), random, info_gain (one-step information gain), info_gain_cost, lookahead, or "
                          "an installed plug-in's name (docs/plugins.md)", choices=POLICY_NAMES),
                    Param("allowed_moves_timeout_s", 5.0, "with limited views: how long a belief waits for the "
                          "avr/allowed_moves of its capture before the node reports it missing, seconds",
                          lo=0.01, hi=600.0))
    announced_params = ("policy",)

    @classmethod
    def parameters(cls) -> tuple[Param, ...]:
        """The node's parameters, ``policy`` taking the built-in names and the installed plug-ins' (their entry
        points in group ``avr.policies`` read now, ``core.policy.registry``)."""
        names = policy_names()
        return tuple(dataclasses.replace(p, choices=names) if p.name == "policy" else p for p in super().parameters())

    def setup(self) -> None:
        self.policies: dict[str, Policy] = {}
        self.policy_name = self.params["policy"]
        self.policy(self.policy_name)  # fail at start-up (e.g. no experience base for rl), not mid-episode
        self.rng: np.random.Generator | None = None
        self.limited = self.parts.view_limits is not None
        self.allowed: OrderedDict[int, MoveSet] = OrderedDict()  # capture stamp -> its allowed moves
        self.held: dict[int, tuple[PointCloud2, float]] = {}  # beliefs waiting for their set: stamp -> (msg, since)
        self.hold_timer: Timer | None = None
        self.pub = topics.create_publisher(self, topics.NEXT_MOVE)
        self.sub_allowed = topics.create_subscription(self, topics.ALLOWED_MOVES, self.on_allowed)
        self.sub = topics.create_subscription(self, topics.BELIEF, self.on_belief)

    def policy(self, name: str) -> Policy:
        if name not in self.policies:
            self.policies[name] = self.parts.make_policy(name)
        return self.policies[name]

    def begin_episode(self, ep: cv.EpisodeStart) -> None:
        self.rng = self.parts.episode_rngs(ep.seed)["policy"]
        self.policy_name = "random" if ep.mode == "train" else self.params["policy"]
        start = cv.stamp_to_ns(ep.header)
        for stamp in [s for s in self.allowed if s < start]:  # sets of earlier episodes (one may precede the start)
            del self.allowed[stamp]
        self.held.clear()

    def _waits_for_sets(self) -> bool:
        """Whether a belief without its set waits: limited views, or sets arriving in this episode."""
        start = self.start_stamp if self.start_stamp is not None else 0
        return self.limited or any(s >= start for s in self.allowed)

    def on_allowed(self, msg: String) -> None:
        try:
            got = cv.AllowedMoves.from_msg(msg)
            moves = MoveSet.from_dict(got.to_dict())
            if moves.dims != self.parts.space.dims:
                raise ValueError(f"a {moves.dims}-D move set for the scenario's {self.parts.space.dims}-D pose space")
        except (cv.ConversionError, ValueError) as err:
            self.errors.report(None, f"bad allowed moves on '{topics.ALLOWED_MOVES.name}': {err}")
            return
        stamp = cv.stamp_to_ns(got.header)
        self.allowed[stamp] = moves
        while len(self.allowed) > KEPT_SETS:
            self.allowed.popitem(last=False)
        waiting = self.held.pop(stamp, None)
        if waiting is not None:
            self._choose(waiting[0], moves)

    def on_belief(self, msg: PointCloud2) -> None:
        stamp = cv.stamp_to_ns(msg.header)
        if not admit("belief", stamp, self.start_stamp, self.seen, self.errors):
            return
        moves = self.allowed.get(stamp)
        if moves is None and self._waits_for_sets():
            self.held[stamp] = (msg, time.monotonic())
            if self.hold_timer is None:
                self.hold_timer = self.create_timer(HOLD_CHECK_S, self._expire_held)
            return
        self._choose(msg, moves)

    def _choose(self, msg: PointCloud2, moves: MoveSet | None) -> None:
        def work() -> Vector3Stamped:
            belief = cloud_belief(self.parts, msg)
            policy = self.policy(self.policy_name)
            assert self.rng is not None  # begin_episode sets it before any belief is admitted
            move = policy.select(belief, self.rng) if moves is None else policy.select(belief, self.rng, allowed=moves)
            return cv.move_to_msg(move, object_header(msg.header))

        out = self.attempt(msg.header, "choose the next move", work)
        if out is not None:
            self.pub.publish(out)

    def _expire_held(self) -> None:
        timeout = float(self.params["allowed_moves_timeout_s"])
        now = time.monotonic()
        for stamp, (msg, since) in list(self.held.items()):
            if now - since >= timeout:
                del self.held[stamp]
                self.errors.report(msg.header, f"no '{topics.ALLOWED_MOVES.name}' for the belief with stamp {stamp} "
                                   f"within {timeout:g} s: the views are limited, and the capture's producer (the "
                                   "simulator or viewpoint_driver) must publish the capture's allowed moves before "
                                   "its image; no move proposed", kind="no_allowed_moves")
        if not self.held and self.hold_timer is not None:
            self.destroy_timer(self.hold_timer)
            self.hold_timer = None


main = ViewpointPolicyNode.main  # the entry point (setup.py)

if __name__ == "__main__":
    main()
