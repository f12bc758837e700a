"""The announcements on ``avr/node_info`` as the planner keeps them: checked, bounded, tied to the graph.

An announcement (:class:`~avr_interfaces.payloads.NodeInfo`) is taken only when its role is one of the graph's and
its fingerprint is the hash of the settings it carries (a copy of a node's announcement with other settings is
refused, naming both hashes); one longer than ``NodeInfo.MAX_CHARS`` is refused before it is parsed. It is kept
under its node name and its content: two different announcements under one node name are a *conflict*
(:meth:`Announcements.conflicts`), never one silently replacing the other.

An announcement counts while a publisher of ``avr/node_info`` of its node name is in the graph. One whose name has
no such publisher for ``grace_s`` (discovery names a node a little after its first message) is forgotten. rclpy
does not tell a subscriber which publisher sent a message (its MessageInfo carries no publisher gid), so
"forgotten once its publisher has gone" goes by the topic's durability: when a publisher of ``avr/node_info`` that
was in the graph has left it, every announcement is dropped and the subscription made anew; what comes back is
the latched announcement of each publisher still there. At most ``max_kept`` announcements are kept (the oldest of
names without a publisher go first), so a flood of announcements holds a bounded amount of memory.
"""
from __future__ import annotations

import json
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Collection, Iterable, Mapping
from typing import TYPE_CHECKING, Any

from avr_interfaces import conversions as cv
from avr_interfaces import topics

from .common import clip

if TYPE_CHECKING:
    from rclpy.node import Node
    from rclpy.subscription import Subscription
    from std_msgs.msg import String

#: announcements kept at most (a graph has six nodes; the rest is room for restarts, conflicts and strangers)
MAX_KEPT = 64
#: seconds an announcement is kept while no publisher of ``avr/node_info`` has its node name
GRACE_S = 10.0
#: how the graph names an endpoint whose node it does not know (yet)
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"

Key = tuple[str, str]  # (node name, hash of the whole announcement)


class Announcements:
    """The announcements heard on ``avr/node_info``; ``fingerprint_of`` is the graph's settings hash, ``roles`` the
    roles a node of the graph can have. Thread-safe: the subscription's callback (:meth:`receive`) runs on an
    executor thread; the planner calls :meth:`refresh`, :meth:`current` and :meth:`conflicts` on its own."""

    def __init__(self, fingerprint_of: Callable[[Mapping[str, Any]], str], roles: Collection[str],
                 max_kept: int = MAX_KEPT, grace_s: float = GRACE_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.fingerprint_of = fingerprint_of
        self.roles = tuple(roles)
        self.max_kept, self.grace_s, self.clock = int(max_kept), float(grace_s), clock
        self._lock = threading.RLock()
        self._kept: OrderedDict[Key, tuple[cv.NodeInfo, float]] = OrderedDict()  # -> (announcement, received at)
        self._node: Node | None = None
        self._subscription: Subscription | None = None
        self._on_refused: Callable[[str], None] | None = None
        self._generation = 0
        self._publishers: set[bytes] = set()  # gids of the avr/node_info publishers seen in the graph
        self._names: set[str] = set()  # node names of the avr/node_info publishers in the graph at the last look
        #: what was refused or forgotten, by kind (``refused``, ``forgotten``, ``rebuilt``)
        self.counts: dict[str, int] = {}
        #: announcements taken (:meth:`add`) so far; a flood may reach the callback only in part:
        #: the reader's history holds ``topics.NODE_INFO.reader_depth`` unread messages, and a
        #: lagging executor loses the oldest
        self.taken = 0

    # -- the subscription -------------------------------------------------------------------------------------
    def listen(self, node: Node, on_refused: Callable[[str], None] | None = None) -> None:
        """Subscribe ``node`` to ``avr/node_info``; ``on_refused`` gets one line per refused announcement."""
        self._node, self._on_refused = node, on_refused
        self._subscription = self._subscribe(self._generation)

    def _subscribe(self, generation: int) -> Subscription:
        assert self._node is not None

        def deliver(msg: String) -> None:
            if generation == self._generation:  # a message still queued for a subscription made before a rebuild
                self.receive(msg)

        return topics.create_subscription(self._node, topics.NODE_INFO, deliver)

    def receive(self, msg: String) -> str | None:
        """Take the announcement in ``msg``; returns (and reports to ``on_refused``) why it was refused, else None."""
        try:
            info = self.check(cv.NodeInfo.from_msg(msg))
        except cv.ConversionError as err:
            why = f"announcement on '{topics.NODE_INFO.name}' refused: {err}"
            self._count("refused")
            if self._on_refused is not None:
                self._on_refused(why)
            return why
        self._look()  # its publisher is in the graph now: remember it, to forget its announcement once it is gone
        self.add(info)
        return None

    def check(self, info: cv.NodeInfo) -> cv.NodeInfo:
        """``info`` if its role is the graph's and its fingerprint the hash of its settings; else ConversionError."""
        if info.role not in self.roles:
            raise cv.ConversionError("role", f"{clip(info.node)} announces role {clip(repr(info.role))}: none of "
                                             f"the graph's ({', '.join(self.roles)})")
        computed = self.fingerprint_of(info.settings)
        if computed != info.fingerprint:
            raise cv.ConversionError("fingerprint", f"{clip(info.node)} ({info.role}) announces fingerprint "
                                                    f"{clip(info.fingerprint)}, but its settings hash to {computed}: "
                                                    f"a forged or damaged announcement, ignored")
        return info

    # -- what is kept ----------------------------------------------------------------------------------------
    def add(self, info: cv.NodeInfo) -> None:
        """Keep ``info`` (unchecked: :meth:`receive` checks); the same announcement twice is kept once."""
        content = json.dumps([info.role, info.scenario, info.fingerprint, info.settings, info.parameters],
                             sort_keys=True, default=str)
        key = (info.node, self.fingerprint_of({"announcement": content}))
        with self._lock:
            self.taken += 1
            self._kept.pop(key, None)
            self._kept[key] = (info, self.clock())
            while len(self._kept) > self.max_kept:
                strangers = [k for k in self._kept if k[0] not in self._names]
                self._kept.pop(strangers[0] if strangers else next(iter(self._kept)))
                self._count("forgotten")

    def refresh(self) -> None:
        """Look at the graph: forget the announcements of names without a publisher for ``grace_s``; when a
        publisher has left, drop every announcement and subscribe anew (the live publishers' latched ones return)."""
        if self._node is None:
            return
        gone = self._look()
        with self._lock:
            if gone:
                self._generation += 1  # from now on the old subscription's messages are dropped
                self._count("rebuilt")
                self._counts_add("forgotten", len(self._kept))
                self._kept.clear()
                self._publishers -= gone
            now = self.clock()
            for key in [k for k, (_, at) in self._kept.items() if k[0] not in self._names and now - at > self.grace_s]:
                del self._kept[key]
                self._count("forgotten")
        if gone:
            assert self._node is not None and self._subscription is not None
            old, self._subscription = self._subscription, self._subscribe(self._generation)
            self._node.destroy_subscription(old)
            self._node.get_logger().info(
                f"{len(gone)} publisher(s) of '{topics.NODE_INFO.name}' left the graph: their announcements are "
                f"forgotten, the latched ones of the publishers still there are read again")

    def _look(self) -> set[bytes]:
        """Note the publishers of ``avr/node_info`` in the graph now; returns the gids seen before that are gone."""
        if self._node is None or self._subscription is None:
            return set()
        infos = self._node.get_publishers_info_by_topic(self._subscription.topic_name)
        live = {bytes(i.endpoint_gid) for i in infos}
        with self._lock:
            gone = self._publishers - live
            self._publishers |= live
            self._names = {i.node_name for i in infos if UNKNOWN_NODE not in i.node_name}
        return gone

    def current(self, nodes: Iterable[str] | None = None) -> list[cv.NodeInfo]:
        """The announcements that count: of node names a publisher of ``avr/node_info`` has (when listening), and
        in ``nodes`` if given; sorted by node, role and fingerprint."""
        wanted = None if nodes is None else set(nodes)
        with self._lock:
            out = [info for (name, _), (info, _) in self._kept.items()
                   if (self._node is None or name in self._names) and (wanted is None or name in wanted)]
        return sorted(out, key=lambda i: (i.node, i.role, i.fingerprint))

    def conflicts(self, nodes: Iterable[str] | None = None) -> dict[str, list[cv.NodeInfo]]:
        """Node name -> its different announcements, for every name that has more than one."""
        by_name: dict[str, list[cv.NodeInfo]] = {}
        for info in self.current(nodes):
            by_name.setdefault(info.node, []).append(info)
        return {name: infos for name, infos in by_name.items() if len(infos) > 1}

    def __len__(self) -> int:
        with self._lock:
            return len(self._kept)

    def _count(self, kind: str) -> None:
        self._counts_add(kind, 1)

    def _counts_add(self, kind: str, n: int) -> None:
        self.counts[kind] = self.counts.get(kind, 0) + n
