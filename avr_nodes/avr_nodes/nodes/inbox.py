"""The answers of one lock-step step, per capture stamp: what the planner and replay wait on.

A coordinator opens a step (its stamp), publishes the request and waits until the answers it needs have
arrived. Callbacks (on executor threads) ``put`` the first valid message per topic of the open step;
an answer for a stamp that is not open is *stale* (an earlier step's, another coordinator's) and a
second one on the same topic a *duplicate*: both are refused, the caller counts them. A node's error
for the step (or, stamped 0, for whatever step is open) ends the wait at once.
"""
from __future__ import annotations

import threading
import time
from collections.abc import Collection
from enum import Enum

__all__ = ["Admission", "InboxError", "StepFailed", "StepInbox", "StepTimedOut"]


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
            self._cond.notify_all()
            return True

    def fail(self, stamp: int, reason: str) -> bool:
        """Record a node's error for the step ``stamp`` (0: the open step); False when no such step is open."""
        with self._cond:
            key = stamp if stamp in self._boxes else (self._current if stamp == 0 else None)
            if key is None:
                return False
            self._errors[key] = reason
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
                self._cond.wait(min(left, 0.5))
