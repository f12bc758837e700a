"""The answers of one lock-step step, per capture stamp: what the planner and replay wait on.

A coordinator opens a step (its stamp), publishes the request and waits until the answers it needs have
arrived. Callbacks (on executor threads) ``put`` the first valid message per topic of the open step;
an answer for a stamp that is not open is *stale* (an earlier step's, another coordinator's) and a
second one on the same topic a *duplicate*: both are refused, the caller counts them (stale ones
per topic and step too, :meth:`StepInbox.note_foreign`: a flood that may have pushed the step's own
answer out of a reader's keep-last history is named in a timeout). A node's error
for the step ends the wait at once; an error stamped 0 (a message so broken it had no stamp: an unreadable
episode start or reset) belongs to no step and ends none.

:class:`Solicited` is the other side of the protocol: a node's record of the capture stamps the coordinator
asked for in the current episode (the episode start and the moves), holding an answer-to-be that came first.
"""
from __future__ import annotations

import threading
import time
from collections import Counter, OrderedDict
from collections.abc import Collection
from enum import Enum
from typing import Generic, TypeVar

__all__ = ["Admission", "InboxError", "Solicited", "StepFailed", "StepInbox", "StepTimedOut"]

M = TypeVar("M")


class Admission(Enum):
    """Whether the inbox takes an answer: ``OPEN`` (yes), ``STALE`` (no step with that stamp is open),
    ``DUPLICATE`` (the step has an answer on that topic already)."""

    OPEN = "open"
    STALE = "stale"
    DUPLICATE = "duplicate"


class InboxError(RuntimeError):
    """A wait ended without the answers: see :class:`StepFailed` and :class:`StepTimedOut`."""

    def __init__(self, stamp: int, text: str) -> None:
        super().__init__(text)
        self.stamp = stamp


class StepFailed(InboxError):
    """A node reported an error for the step; ``reason`` is its text (``"<node>: <message>"``)."""

    def __init__(self, stamp: int, reason: str) -> None:
        super().__init__(stamp, reason)
        self.reason = reason


class StepTimedOut(InboxError):
    """The answers did not arrive within the timeout; ``received`` names the topics that did."""

    def __init__(self, stamp: int, received: Collection[str], timeout: float) -> None:
        super().__init__(stamp, f"stamp {stamp}: no complete answer within {timeout:g} s")
        self.received = frozenset(received)
        self.timeout = timeout


class StepInbox:
    """The open step's answers (topic name -> decoded value) and errors, guarded by one Condition.

    Thread-safe: callbacks call :meth:`admission`, :meth:`put` and :meth:`fail`; the coordinator calls
    :meth:`open`, :meth:`wait` and :meth:`received`.
    """

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._boxes: dict[int, dict[str, object]] = {}
        self._errors: dict[int, str] = {}
        self._current: int | None = None
        #: what each blocked :meth:`wait` waits for (stamp, names): a put wakes the waiters only when it completes
        #: one of them (a step has ~7 answers; waking the coordinator's thread at each would contend for the GIL)
        self._waiting: list[tuple[int, Collection[str]]] = []
        #: per topic, the messages of other stamps (stale ones) that came while the open step
        #: waited: a flood
        self._foreign: Counter[str] = Counter()

    @property
    def current(self) -> int | None:
        """The stamp of the open step (None before the first)."""
        with self._cond:
            return self._current

    def open(self, stamp: int) -> None:
        """Start the step ``stamp``: from now on only its answers are kept (earlier steps' are stale)."""
        with self._cond:
            self._boxes = {stamp: {}}
            self._current = stamp
            self._foreign = Counter()

    def note_foreign(self, name: str) -> None:
        """A message on ``name`` for no open step came (a stale one: another step's, another
        coordinator's)."""
        with self._cond:
            self._foreign[name] += 1

    def foreign(self) -> dict[str, int]:
        """Topic name -> messages of other stamps since the open step was opened
        (:meth:`note_foreign`)."""
        with self._cond:
            return dict(self._foreign)

    def admission(self, stamp: int, name: str) -> Admission:
        """Whether :meth:`put` would take an answer on ``name`` for ``stamp`` (check before decoding it)."""
        with self._cond:
            box = self._boxes.get(stamp)
            if box is None:
                return Admission.STALE
            return Admission.DUPLICATE if name in box else Admission.OPEN

    def put(self, stamp: int, name: str, value: object) -> bool:
        """Keep ``value`` as the step's answer on ``name`` if the step is open and has none yet."""
        with self._cond:
            box = self._boxes.get(stamp)
            if box is None or name in box:
                return False
            box[name] = value
            if any(s == stamp and name in names and all(n in box for n in names) for s, names in self._waiting):
                self._cond.notify_all()
            return True

    def fail(self, stamp: int, reason: str) -> bool:
        """Record a node's error for the step ``stamp``; False when no such step is open (stamp 0: no step)."""
        with self._cond:
            if stamp == 0 or stamp not in self._boxes:
                return False
            self._errors[stamp] = reason
            self._cond.notify_all()
            return True

    def received(self, stamp: int) -> dict[str, object]:
        """A copy of the answers of step ``stamp`` so far (empty when it is not open)."""
        with self._cond:
            return dict(self._boxes.get(stamp, {}))

    def wait(self, stamp: int, names: Collection[str], timeout: float) -> dict[str, object]:
        """Block until step ``stamp`` has an answer on every topic of ``names``; return a copy of its answers.

        Raises :class:`StepFailed` as soon as a node reported an error for the step, :class:`StepTimedOut`
        after ``timeout`` seconds.
        """
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                box = self._boxes.get(stamp, {})
                if stamp in self._errors:
                    raise StepFailed(stamp, self._errors[stamp])
                if all(n in box for n in names):
                    return dict(box)
                left = deadline - time.monotonic()
                if left <= 0:
                    raise StepTimedOut(stamp, box, timeout)
                waiting = (stamp, names)
                self._waiting.append(waiting)
                try:
                    self._cond.wait(min(left, 0.5))
                finally:
                    self._waiting.remove(waiting)


class Solicited(Generic[M]):
    """The capture stamps of the current episode that the coordinator asked for: the episode start's (``open``)
    and its moves' (``ask``). A message for a stamp not (yet) asked for is held (``hold``, at most
    ``max_held``) until its move comes; it is *unsolicited* once a later capture was handled (``checked``), the
    episode ends (``open`` of the next) or the holding space is full. Those methods return the unsolicited
    messages for the caller to refuse. Not thread-safe: one node's callbacks (one executor thread) use it."""

    def __init__(self, max_held: int = 8, max_asked: int = 256) -> None:
        self.max_held, self.max_asked = max_held, max_asked
        self._start: int | None = None
        self._asked: OrderedDict[int, None] = OrderedDict()
        self._held: OrderedDict[int, M] = OrderedDict()

    def open(self, start: int) -> list[M]:
        """A new episode starting at ``start``; returns the messages still held (unsolicited)."""
        held = list(self._held.values())
        self._held.clear()
        self._asked.clear()
        self._start = start
        return held

    def ask(self, stamp: int) -> M | None:
        """The coordinator asked for the capture ``stamp`` (a move); returns the message held for it, if any."""
        if self._start is None or stamp <= self._start:
            return None
        self._asked[stamp] = None
        while len(self._asked) > self.max_asked:
            self._asked.popitem(last=False)
        return self._held.pop(stamp, None)

    def asked(self, stamp: int) -> bool:
        """Whether ``stamp`` is a capture of the current episode the coordinator asked for."""
        return stamp == self._start or stamp in self._asked

    def hold(self, stamp: int, msg: M) -> list[M]:
        """Keep ``msg`` until its move comes (the first per stamp); returns the oldest held ones pushed out."""
        self._held.setdefault(stamp, msg)
        out = []
        while len(self._held) > self.max_held:
            out.append(self._held.popitem(last=False)[1])
        return out

    def checked(self, stamp: int) -> list[M]:
        """The capture ``stamp`` was handled: held messages of earlier stamps are unsolicited; returns them."""
        old = [s for s in self._held if s < stamp]
        return [self._held.pop(s) for s in old]
