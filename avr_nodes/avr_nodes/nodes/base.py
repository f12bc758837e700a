"""``RecognitionNode``: the scaffold of the four recognition nodes (feature_extractor, belief_fusion,
viewpoint_policy, termination).

It declares the ``scenario`` parameter (and the node's own), loads the scenario's
:class:`~avr_nodes.nodes.components.Components` when none are given, sets up the error reporter and the stamp
book, announces what the node runs with on the latched ``avr/node_info`` (``consistency``), and handles
``avr/episode``: an episode start whose fingerprint for this node's role is not the node's own is refused
(an error on ``avr/errors`` naming both fingerprints and scenarios) and the node takes no part in that
episode; an accepted one opens the episode (``start_stamp``) and calls :meth:`begin_episode`. An episode start
stamped before the newest one seen is stale: refused (an error naming topic and stamp), the running episode goes on.
One stamped more than ``future_margin_s`` ahead of the node's clock is refused too (``common.StampWindow``), and
one a little ahead counts as the moment it arrived: a message from the future never locks the planner out.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, ClassVar, TypeVar

from rclpy.node import Node
from std_msgs.msg import Header, String

from avr_interfaces import conversions as cv
from avr_interfaces import frames, topics
from avr_nodes.core.params import Param

from . import components, overrides
from .common import (
    ErrorReporter,
    StampBook,
    StampWindow,
    declare,
    describe,
    future_margin_param,
    node_clock_ns,
    read_episode_start,
    run_single,
    scenario_param,
)
from .consistency import fingerprint, refusal

T = TypeVar("T")


class RecognitionNode(Node):
    """A recognition node; subclasses set :attr:`role`, :attr:`extra_params` and implement :meth:`setup`
    (publishers, subscriptions, state) and, if they keep per-episode state, :meth:`begin_episode`."""

    role: ClassVar[str]
    extra_params: ClassVar[tuple[Param, ...]] = ()
    #: the node parameters that are no scenario setting, announced (and logged) but not compared
    announced_params: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def parameters(cls) -> tuple[Param, ...]:
        """Every parameter the node declares: the scenario, the future margin and :attr:`extra_params`."""
        return (scenario_param(), future_margin_param(), *cls.extra_params)

    def __init__(self, parts: components.Components | None = None, **node_kwargs: Any) -> None:
        super().__init__(self.role, **node_kwargs)
        self.params = declare(self, self.parameters())
        # started on its own: the scenario keys it was given (-p t_max:=1, a --params-file) apply to
        # its scenario
        self.parts = parts if parts is not None else components.load(
            self.params["scenario"], overrides=overrides.given_scenario_values(self))
        # a scenario key given as a parameter that its scenario does not hold: refused
        overrides.refuse_ignored(self)
        self.errors = ErrorReporter(self)
        self.seen = StampBook()
        self.start_stamp: int | None = None  # the open episode's first capture (None: no episode to take part in)
        self.refused_from: int | None = None  # the first capture of a refused episode (None: none refused)
        # the newest episode start taken or refused: its stamp, and what it counts as (at most the moment it came, see
        # common.StampWindow); a start at or before that is stale
        self.last_start_stamp = 0
        self.latest_start = 0
        self.window = StampWindow(node_clock_ns(self), self.params["future_margin_s"])
        # first: an executor serves a node's ready subscriptions in the order they were made, so an episode start
        # that arrives together with the episode's first input is handled first
        self.sub_episode = topics.create_subscription(self, topics.EPISODE, self.on_episode)
        self.setup()
        settings = self.parts.node_settings(self.role)
        self.node_info = cv.NodeInfo(self.get_name(), self.role, self.parts.scenario or self.params["scenario"],
                                     fingerprint(settings), settings,
                                     {k: self.params[k] for k in self.announced_params})
        self.pub_info = topics.create_publisher(self, topics.NODE_INFO)
        self.pub_info.publish(self.node_info.to_msg())

    @classmethod
    def main(cls, args: Sequence[str] | None = None) -> None:
        """The node's executable: started on its own (``common.run_single``), it loads its scenario's components."""
        run_single(cls, args)

    # -- hooks --------------------------------------------------------------------------------
    def setup(self) -> None:
        """Publishers, subscriptions and state of the node (called once ``params``, ``parts``, ``errors`` and
        ``seen`` exist)."""

    def begin_episode(self, ep: cv.EpisodeStart) -> None:
        """Reset the per-episode state for the accepted episode ``ep`` (``start_stamp`` is set); an exception
        refuses the episode with its message."""

    # -- episode starts -----------------------------------------------------------------------
    def on_episode(self, msg: String) -> None:
        ep = read_episode_start(msg, self.errors)
        if ep is None:
            return
        stamp = cv.stamp_to_ns(ep.header)
        future = self.window.refusal(topics.EPISODE.name, stamp)
        if future is not None:  # never the newest: it would make every later episode start stale
            self.errors.report(ep.header, f"episode start {ep.episode}: {future}; the running episode goes on",
                               kind="future")
            return
        if self.last_start_stamp and stamp == self.last_start_stamp:
            self.errors.drop("duplicate", f"duplicate episode start (stamp {stamp}) ignored")
            return
        if self.latest_start and stamp <= self.latest_start:  # an old episode start sent again: the episode goes on
            self.errors.report(ep.header, f"stale episode start on '{topics.EPISODE.name}' (stamp {stamp}) "
                               f"ignored: the current episode started at stamp {self.last_start_stamp}; the "
                               f"running episode goes on", kind="stale")
            return
        self.last_start_stamp, self.latest_start = stamp, self.window.settled(stamp)
        expected = ep.fingerprints.get(self.role)
        if expected is not None and expected != self.node_info.fingerprint:
            self.start_stamp, self.refused_from = None, stamp
            self.errors.report(ep.header, refusal(self.get_name(), ep, self.node_info.scenario,
                                                  self.node_info.fingerprint, self.role), kind="refused_episode")
            return
        self.start_stamp, self.refused_from = stamp, None
        self.seen.clear()
        try:
            self.begin_episode(ep)
        except Exception as err:  # e.g. no filter: the episode's captures wait (bounded) and are dropped
            self.start_stamp = None
            self.errors.report(ep.header, f"cannot start episode {ep.episode}: {describe(err)}")

    def attempt(self, header: Header, what: str, work: Callable[[], T]) -> T | None:
        """``work()``, or None after reporting ``cannot {what}`` with the error for the capture of ``header`` (bad
        input: a ConversionError, the core's ValueErrors; or anything unforeseen: the node goes on)."""
        try:
            return work()
        except Exception as err:
            self.errors.report(header, f"cannot {what}: {describe(err)}")
            return None

    def refused(self, stamp: int) -> bool:
        """True for a capture of a refused episode (it is dropped and counted, never answered)."""
        if self.refused_from is None or stamp < self.refused_from:
            return False
        self.errors.drop("refused_episode", f"capture {stamp} of a refused episode ignored")
        return True


def object_header(header: Header) -> Header:
    """``header``'s stamp in the object frame (``frames.OBJECT``): beliefs, pose estimates and moves."""
    return cv.make_header(header, frames.OBJECT)
