"""The ``Recorder`` node: records topics of the avr graph into a rosbag2 (MCAP) bag.

Use inside another process (the planner) or standalone::

    recorder = Recorder(context=ctx, bag_path=default_bag_path("./runs", "cups"))
    executor.add_node(recorder)
    try:
        ...  # run the loop
    finally:
        recorder.close()          # idempotent; also runs at interpreter exit and context shutdown

    python -m avr_nodes.bags.recorder --runs-dir ./runs --scenario cups   # like `ros2 bag record`

It subscribes to every topic with ``raw=True``: the serialized CDR bytes go straight from rclpy into a
:class:`avr_nodes.bags.writer.BagWriter` (a queue drained by a writer thread), so the executor never waits
for the disk. Each subscription uses the topic's reliability and durability from ``avr_interfaces.qos``
(latched topics deliver their last value to the recorder) and a keep-all history (``depth=None``, the
default), so a burst of messages waits in the DDS reader until the executor takes it instead of being
overwritten (a keep-last depth of 10 lost half of a 2000-image burst here). Messages the recorder
could not keep are counted: ``dropped`` (queue full, write error) and ``lost`` (reported lost by the
middleware).

Signals: rclpy turns SIGINT into ``KeyboardInterrupt``; SIGTERM kills the process unless a Python handler
exists. Call :func:`install_signal_handlers` before ``rclpy.init`` so SIGTERM raises ``SystemExit`` (and
wakes a blocked executor), and the ``finally: recorder.close()`` runs in both cases.
"""
from __future__ import annotations

import argparse
import atexit
import logging
import signal
import sys
import threading
import time
import weakref
from collections.abc import Iterable, Sequence
from functools import partial
from pathlib import Path
from types import FrameType
from typing import Any, Protocol

from rclpy.context import Context
from rclpy.event_handler import QoSMessageLostInfo, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription

from avr_interfaces.topics import TOPICS, Topic

from .layout import DEFAULT_RUNS_DIR, default_bag_path
from .writer import DEFAULT_FLUSH_INTERVAL, DEFAULT_MAX_QUEUE_BYTES, BagSummary, BagWriter, TopicSpec

log = logging.getLogger(__name__)

DEFAULT_SETTLE = 0.1
"""Seconds without a new message after which ``close`` considers nothing more in flight."""
#: arm rmw's MESSAGE_LOST event on every recorded topic. Off: with the pinned rmw_fastrtps
#: (8.4.x), taking the event (rmw's lock, then the reader's) races the reader's on_sample_lost
#: (the reverse order), an AB-BA deadlock that froze the whole planner process, GIL held, in
#: a hostile soak's flood (fixed upstream in ros2/rmw_fastrtps#890, not in these wheels)
MESSAGE_LOST_EVENTS = False
DEFAULT_DEPTH: int | None = None
"""History of the recorder's subscriptions: None keeps all (the DDS reader holds every message until the
executor takes it, so a burst is never overwritten); an int is a keep-last depth (at least the topic's)."""


class _Log(Protocol):
    """What the recorder logs through: the node's logger, or Python's after the context went down."""

    def info(self, message: str) -> object: ...

    def warning(self, message: str) -> object: ...

    def error(self, message: str) -> object: ...


def recorder_qos(t: Topic, depth: int | None = DEFAULT_DEPTH) -> QoSProfile:
    """The recorder's subscription profile for topic ``t``: the topic's reliability/durability, a deep history.

    ``depth=None`` keeps all (the DDS reader never overwrites a message the executor has not taken).
    """
    q = t.qos
    if depth is None:
        return QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=max(1, int(q.depth)),
                          reliability=q.reliability, durability=q.durability)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(int(depth), int(q.depth)),
                      reliability=q.reliability, durability=q.durability)


def topic_spec(t: Topic, resolved_name: str) -> TopicSpec:
    """The ROS-free description of topic ``t`` (fully qualified name, type, offered QoS) for the bag."""
    q = t.qos
    return TopicSpec(
        name=resolved_name,
        type_name=t.type_name,
        reliability="best_effort" if q.reliability == ReliabilityPolicy.BEST_EFFORT else "reliable",
        durability="transient_local" if q.durability == DurabilityPolicy.TRANSIENT_LOCAL else "volatile",
        depth=int(q.depth),
    )


class Recorder(Node):
    """An rclpy node recording ``topics`` (default: every topic of the avr graph) to ``bag_path``.

    ``enabled=False`` makes a node that subscribes to nothing and writes no bag (recording turned off).
    """

    def __init__(self, *, context: Context | None = None, bag_path: str | Path | None = None,
                 topics: Sequence[Topic] = TOPICS, namespace: str = "", node_name: str = "avr_recorder",
                 enabled: bool = True, depth: int | None = DEFAULT_DEPTH, max_queue_bytes: int = DEFAULT_MAX_QUEUE_BYTES,
                 flush_interval: float = DEFAULT_FLUSH_INTERVAL, custom_data: dict[str, str] | None = None,
                 **node_kwargs: Any) -> None:
        super().__init__(node_name, namespace=namespace or None, context=context, **node_kwargs)
        if depth is not None and depth < 1:
            raise ValueError(f"Recorder depth must be >= 1, got {depth}")
        self.enabled = bool(enabled)
        self.bag_path: Path | None = Path(bag_path) if bag_path is not None else None
        self._lock = threading.Lock()
        self._close_lock = threading.Lock()
        self._closed = False  # callbacks record nothing more
        self._done = False  # the bag is closed
        self._received = 0
        self._context_down = False
        self._lost = 0
        self._summary: BagSummary | None = None
        self._writer: BagWriter | None = None
        self._subscriptions_by_topic: dict[str, Subscription] = {}
        if not self.enabled:
            self.get_logger().info("recording is off")
            return
        if self.bag_path is None:
            raise ValueError("Recorder: bag_path is required when recording is on "
                             "(use avr_nodes.bags.default_bag_path(runs_dir, scenario)) or pass enabled=False")
        topics = list(topics)
        if not topics:
            raise ValueError("Recorder: give at least one topic to record")
        resolved = [self.resolve_topic_name(t.name) for t in topics]
        self._writer = BagWriter(self.bag_path, [topic_spec(t, r) for t, r in zip(topics, resolved)],
                                 max_queue_bytes=max_queue_bytes, flush_interval=flush_interval,
                                 custom_data=custom_data)
        atexit.register(_close_at_exit, weakref.ref(self))
        try:
            for t, name in zip(topics, resolved):
                events = (SubscriptionEventCallbacks(message_lost=partial(self._on_lost, name))
                          if MESSAGE_LOST_EVENTS else None)
                try:
                    sub = self.create_subscription(t.msg_type, name, partial(self._on_message, name),
                                                   recorder_qos(t, depth), raw=True, event_callbacks=events)
                except Exception:  # middleware without message-lost events
                    sub = self.create_subscription(t.msg_type, name, partial(self._on_message, name),
                                                   recorder_qos(t, depth), raw=True)
                self._subscriptions_by_topic[name] = sub
        except BaseException:  # e.g. Ctrl-C during start-up: leave a closed (empty) bag, not a broken one
            self.close(settle=0)
            raise
        try:
            self.context.on_shutdown(self._on_context_shutdown)
        except Exception:  # an uninitialised context: close() still works
            pass
        self.get_logger().info(f"recording {len(topics)} topics to {self.bag_path}")

    # -- callbacks ----------------------------------------------------------------------------------
    def _on_message(self, topic: str, data: bytes, info: object = None) -> None:
        stamp = 0
        if isinstance(info, dict):
            stamp = int(info.get("received_timestamp") or 0)
        with self._lock:
            if self._closed or self._writer is None:
                return  # arrived after the end of the recording
            self._received += 1
            self._writer.put(topic, stamp or time.time_ns(), data)

    def _take_waiting(self) -> int:
        """Take every message waiting in the subscriptions' DDS readers (whoever spins the executor)."""
        n = 0
        for name, sub in self._subscriptions_by_topic.items():
            while True:
                try:
                    with sub.handle:
                        got = sub.handle.take_message(sub.msg_type, True)
                except Exception:  # destroyed subscription or context: nothing more to take
                    break
                if got is None:
                    break
                self._on_message(name, got[0], got[1] if len(got) > 1 else None)
                n += 1
        return n

    def _settle(self, settle: float, limit: float) -> None:
        """Record what is in flight: take waiting messages until none arrived for ``settle`` seconds.

        Not after a shutdown (SIGINT): the signal may have interrupted a callback and lost the message in
        hand; taking the later ones would leave a gap, while stopping keeps the bag a complete prefix.
        """
        if settle <= 0 or not self._context_ok():
            return
        start = last_change = time.monotonic()
        with self._lock:
            seen = self._received
        while time.monotonic() - start < limit:
            self._take_waiting()
            with self._lock:
                now_seen = self._received
            if now_seen != seen:
                seen, last_change = now_seen, time.monotonic()
            elif time.monotonic() - last_change >= settle:
                break
            time.sleep(0.005)

    def _on_lost(self, topic: str, status: QoSMessageLostInfo) -> None:
        n = int(getattr(status, "total_count_change", 0) or 0)
        if n:
            with self._lock:
                self._lost += n
            self.get_logger().error(f"the middleware lost {n} message(s) on {topic} before the recorder took them")

    def _on_context_shutdown(self) -> None:
        # runs inside Context.shutdown() holding the context's lock: never call context.ok() from here
        self._context_down = True
        self.close()

    def _context_ok(self) -> bool:
        return not self._context_down and self.context.ok()

    # -- matching ---------------------------------------------------------------------------------------
    def unmatched(self) -> dict[str, tuple[int, int]]:
        """Recorded topics whose known publishers are not all matched yet: name -> (matched, known)."""
        out = {}
        for name, sub in self._subscriptions_by_topic.items():
            known = self.count_publishers(name)
            matched = sub.get_publisher_count()
            if matched < known:
                out[name] = (matched, known)
        return out

    def wait_for_publishers(self, timeout: float = 10.0) -> bool:
        """Wait until every publisher the graph knows on a recorded topic is matched with the recorder.

        Call it after the graph is up and before the first message that must be in the bag (publishers in
        other processes are matched only after discovery). True when all are matched; False (and a log
        naming the topics) after ``timeout`` seconds.
        """
        deadline = time.monotonic() + timeout
        while True:
            left = self.unmatched()
            if not left:
                return True
            if time.monotonic() > deadline:
                self.get_logger().error("the recorder is not matched with every publisher after "
                                        f"{timeout:g} s: " + ", ".join(f"{k} ({m} of {n})" for k, (m, n) in
                                                                      sorted(left.items())))
                return False
            time.sleep(0.02)

    # -- state ----------------------------------------------------------------------------------------
    @property
    def topics(self) -> tuple[str, ...]:
        """Fully qualified names of the recorded topics."""
        return tuple(self._subscriptions_by_topic)

    @property
    def written(self) -> dict[str, int]:
        """Messages written to the bag so far, per topic."""
        return self._writer.written if self._writer is not None else {}

    @property
    def flushed(self) -> int:
        """Messages already in the bag's file (what a killed process leaves for avr_nodes.bags.recover_bag)."""
        return self._writer.flushed if self._writer is not None else 0

    @property
    def dropped(self) -> int:
        """Messages received but not written (queue full, write error) plus those the middleware lost."""
        with self._lock:
            lost = self._lost
        return lost + (self._writer.dropped if self._writer is not None else 0)

    @property
    def lost(self) -> int:
        with self._lock:
            return self._lost

    @property
    def error(self) -> str | None:
        """The write error that stopped recording, if any."""
        return self._writer.error if self._writer is not None else None

    @property
    def closed(self) -> bool:
        return self._done

    def set_custom_data(self, key: str, value: str) -> None:
        """Set a ``custom_data`` entry of the bag's metadata (e.g. a setting known only after start); no-op when
        recording is off."""
        if self._writer is not None:
            self._writer.set_custom_data(key, value)

    # -- closing ------------------------------------------------------------------------------------
    def close(self, settle: float = DEFAULT_SETTLE, settle_limit: float = 2.0) -> BagSummary | None:
        """Stop recording, write what is queued, close the bag (metadata.yaml). Idempotent; None when off.

        While the context is up, first records the messages still in flight (e.g. the decision published
        just before): it takes waiting messages until none arrived for ``settle`` seconds (at most
        ``settle_limit`` seconds). After a SIGINT (context shut down) it closes at once: the bag holds every
        message up to the last one the callbacks delivered.
        """
        with self._close_lock:
            if self._done:
                return self._summary
            if self._writer is None:
                with self._lock:
                    self._closed = self._done = True
                return None
            self._settle(settle, settle_limit)
            with self._lock:
                self._closed = True
            summary = self._finish()
            self._done = True
            return summary

    def _finish(self) -> BagSummary:
        assert self._writer is not None
        summary = self._writer.close()
        with self._lock:
            summary.dropped += self._lost
            self._summary = summary
        logger: _Log = self.get_logger() if self._context_ok() else log  # rosout is gone after shutdown
        text = (f"bag {summary.path}: {summary.message_count} messages on "
                f"{sum(1 for v in summary.written.values() if v)} topics, {summary.dropped} dropped")
        if summary.error:
            logger.error(f"{text}; {summary.error}")
        elif summary.dropped:
            logger.warning(text)
        else:
            logger.info(text)
        return summary

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def add_recording_arguments(parser: argparse.ArgumentParser) -> None:
    """``--runs-dir`` and ``--no-record`` for a program that records its runs (the planner)."""
    parser.add_argument("--runs-dir", type=Path, default=DEFAULT_RUNS_DIR,
                        help="directory for the run's bag, named <UTC time>_<scenario> (default ./runs)")
    parser.add_argument("--no-record", action="store_true", help="do not record the run into a bag")
    parser.add_argument("--keep-bags", type=int, default=None, metavar="N",
                        help="after the run keep only the newest N bags of --runs-dir "
                             "(default: all)")
    parser.add_argument("--keep-gb", type=float, default=None, metavar="G",
                        help="after the run remove the oldest bags of --runs-dir beyond G GB in "
                             "all (default: no limit)")


def run_recorder(context: Context, scenario: str, runs_dir: str | Path = DEFAULT_RUNS_DIR, enabled: bool = True,
                 custom_data: dict[str, str] | None = None, **kwargs: Any) -> Recorder:
    """The Recorder of one run: every avr topic into a new bag ``default_bag_path(runs_dir, scenario)``.

    ``custom_data`` gets ``scenario`` (replay reads it). ``enabled=False``: recording off.
    """
    data = {"scenario": str(scenario), **(custom_data or {})}
    path = default_bag_path(runs_dir, scenario) if enabled else None
    return Recorder(context=context, bag_path=path, enabled=enabled, custom_data=data, **kwargs)


def _close_at_exit(ref: weakref.ReferenceType[Recorder]) -> None:
    recorder = ref()
    if recorder is not None:
        try:
            recorder.close()
        except Exception as exc:  # noqa: BLE001 - at exit: report, never raise
            sys.stderr.write(f"recorder: closing the bag at exit failed: {exc}\n")


def _raise_terminated(signum: int, _frame: FrameType | None) -> None:
    raise SystemExit(128 + signum)


def install_signal_handlers(signals: Iterable[int] = (signal.SIGTERM,)) -> None:
    """Make SIGTERM raise ``SystemExit(143)`` so ``finally`` blocks (``recorder.close()``) run.

    Call in the main thread before ``rclpy.init``: rclpy's own handler then wakes blocked executors and
    chains to this one. SIGINT is left to rclpy (``KeyboardInterrupt``). Only replaces default dispositions.
    """
    if threading.current_thread() is not threading.main_thread():
        raise RuntimeError("install_signal_handlers must be called from the main thread")
    for sig in signals:
        if signal.getsignal(sig) in (signal.SIG_DFL, None):
            signal.signal(sig, _raise_terminated)


# ------------------------------------------------------------------------------------------- standalone

def main(argv: Sequence[str] | None = None) -> int:
    """Record every avr topic until Ctrl-C / SIGTERM (the equivalent of ``ros2 bag record`` for avr)."""
    parser = argparse.ArgumentParser(prog="python -m avr_nodes.bags.recorder", description=main.__doc__)
    parser.add_argument("--runs-dir", default=str(DEFAULT_RUNS_DIR),
                        help="directory for new bags (default ./runs); a bag is <UTC time>_<scenario>")
    parser.add_argument("--scenario", default="run", help="scenario name in the bag's name (default run)")
    parser.add_argument("--output", default=None, help="exact bag directory (overrides --runs-dir/--scenario)")
    parser.add_argument("--namespace", default="", help="namespace of the avr graph (default: none)")
    parser.add_argument("--depth", type=int, default=None, help="keep-last history depth (default: keep all)")
    args = parser.parse_args(argv)
    from avr_nodes.nodes.common import ensure_local_discovery

    ensure_local_discovery()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    install_signal_handlers()
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(context=context)
    bag = Path(args.output) if args.output else default_bag_path(args.runs_dir, args.scenario)
    recorder: Recorder | None = None
    executor = SingleThreadedExecutor(context=context)
    summary = None
    try:
        recorder = Recorder(context=context, bag_path=bag, namespace=args.namespace, depth=args.depth,
                            custom_data={"scenario": args.scenario})
        executor.add_node(recorder)
        print(f"recording to {bag} (Ctrl-C to stop)", flush=True)
        while context.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, SystemExit):
        pass
    finally:
        if recorder is not None:
            summary = recorder.close()
        executor.shutdown(timeout_sec=0)
        if recorder is not None:
            recorder.destroy_node()
        context.try_shutdown()
    if summary is not None:
        print(f"bag {summary.path}: {summary.message_count} messages, {summary.dropped} dropped", flush=True)
        return 1 if summary.error else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
