"""Writing a bag: :class:`BagWriter`, fed through a queue and written by a thread of its own.

ROS-free (no rclpy, no message packages): the rclpy side is :mod:`avr_nodes.bags.recorder`, which
subscribes with ``raw=True`` and hands the serialized CDR bytes to a :class:`BagWriter`.

Writing never blocks the caller: :meth:`BagWriter.put` appends to a queue that a writer thread drains.
Every message that cannot be written is counted (``dropped``); a write error (disk full, I/O error)
stops the writer, is reported (``error``) and the bag is closed so that everything written before it
stays readable. The writer thread closes the pending MCAP chunk and flushes the file every
``flush_interval`` seconds, so a run that dies without closing loses at most that much
(:func:`avr_nodes.bags.recovery.recover_bag` rescues it).
"""
from __future__ import annotations

import logging
import queue
import threading
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

from .layout import BAG_VERSION, TYPESTORE, BagError, typestore

log = logging.getLogger(__name__)

DEFAULT_MAX_QUEUE_BYTES = 512 * 2**20
"""Bytes the writer queue may hold before :meth:`BagWriter.put` drops (and counts) messages."""
DEFAULT_FLUSH_INTERVAL = 1.0
"""Seconds between chunk flushes of the writer thread."""

_Item = tuple[str, int, bytes]  # topic, bag time (ns), serialized message
_STOP: _Item = ("", -1, b"")  # the end of the queue (compared by identity)


@dataclass(frozen=True)
class TopicSpec:
    """A topic to record: fully qualified name, ROS type name and the publisher's offered QoS."""

    name: str  # e.g. '/avr/image'
    type_name: str  # e.g. 'sensor_msgs/msg/Image'
    reliability: str = "reliable"  # 'reliable' | 'best_effort'
    durability: str = "volatile"  # 'volatile' | 'transient_local'
    depth: int = 10

    def qos(self) -> Qos:
        """The offered QoS profile as rosbags stores it in metadata.yaml (``ros2 bag play`` reuses it)."""
        rel = {"reliable": QosReliability.RELIABLE, "best_effort": QosReliability.BEST_EFFORT}
        dur = {"volatile": QosDurability.VOLATILE, "transient_local": QosDurability.TRANSIENT_LOCAL}
        if self.reliability not in rel or self.durability not in dur:
            raise ValueError(f"topic {self.name}: reliability must be one of {sorted(rel)} and durability one of "
                             f"{sorted(dur)}, got {self.reliability!r}, {self.durability!r}")
        infinite = QosTime(sec=0, nsec=0)
        return Qos(history=QosHistory.KEEP_LAST, depth=int(self.depth), reliability=rel[self.reliability],
                   durability=dur[self.durability], deadline=infinite, lifespan=infinite,
                   liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=infinite,
                   avoid_ros_namespace_conventions=False)


@dataclass
class BagSummary:
    """What a closed :class:`BagWriter` wrote."""

    path: Path
    written: dict[str, int]  # messages per topic in the bag
    dropped: int  # messages offered but not in the bag
    error: str | None  # the write error that stopped the writer, if any

    @property
    def message_count(self) -> int:
        return sum(self.written.values())


class BagWriter:
    """A rosbag2 (MCAP) bag fed through a queue and written by a thread of its own.

    ``put`` is cheap and never blocks (safe to call from an executor callback); ``close`` drains the
    queue, writes the MCAP summary and metadata.yaml and is idempotent. Use as a context manager or
    call ``close``.
    """

    def __init__(self, path: str | Path, topics: Sequence[TopicSpec], *,
                 max_queue_bytes: int = DEFAULT_MAX_QUEUE_BYTES, flush_interval: float = DEFAULT_FLUSH_INTERVAL,
                 custom_data: dict[str, str] | None = None) -> None:
        self.path = Path(path)
        if not topics:
            raise ValueError(f"bag {self.path}: give at least one topic to record")
        if max_queue_bytes <= 0:
            raise ValueError(f"max_queue_bytes must be > 0, got {max_queue_bytes}")
        if not flush_interval > 0:
            raise ValueError(f"flush_interval must be > 0 seconds, got {flush_interval}")
        names = [t.name for t in topics]
        if len(set(names)) != len(names):
            raise ValueError(f"bag {self.path}: topics must be unique, got {names}")
        store = typestore()
        for t in topics:
            if t.type_name not in store.types:
                raise ValueError(f"bag {self.path}: topic {t.name} has type {t.type_name}, unknown to the "
                                 f"{TYPESTORE.value} typestore")
        self.topics = tuple(topics)
        self.max_queue_bytes = int(max_queue_bytes)
        self.flush_interval = float(flush_interval)
        self._lock = threading.Lock()
        self._queue: queue.SimpleQueue[_Item] = queue.SimpleQueue()
        self._queued_bytes = 0
        self._accepting = True
        self._closed = False
        self._written: Counter[str] = Counter()
        self._flushed = 0
        self._dropped = 0
        self._error: str | None = None
        self._summary: BagSummary | None = None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
            for key, value in (custom_data or {}).items():
                self._writer.set_custom_data(str(key), str(value))
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f"cannot create bag {self.path}: {exc}; choose a new bag path in a writable "
                           f"runs directory") from exc
        self._connections = {t.name: self._writer.add_connection(t.name, t.type_name, typestore=store,
                                                                 offered_qos_profiles=[t.qos()])
                             for t in self.topics}
        self._thread = threading.Thread(target=self._run, name=f"bag-writer:{self.path.name}", daemon=True)
        self._thread.start()
        log.debug("recording to bag %s (%d topics)", self.path, len(self.topics))

    # -- producer side ------------------------------------------------------------------------------
    def put(self, topic: str, timestamp_ns: int, data: bytes | bytearray | memoryview) -> bool:
        """Queue one serialized (CDR) message; False (and counted as dropped) when it cannot be recorded."""
        size = len(data)
        with self._lock:
            if not self._accepting or topic not in self._connections or \
                    self._queued_bytes + size > self.max_queue_bytes:
                self._dropped += 1
                if topic not in self._connections:
                    log.error("bag %s: topic %s is not recorded (known: %s); message dropped", self.path, topic,
                              sorted(self._connections))
                return False
            self._queued_bytes += size
        self._queue.put((topic, int(timestamp_ns), bytes(data)))
        return True

    @property
    def written(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        with self._lock:
            return dict(self._written)

    @property
    def flushed(self) -> int:
        """Messages already in the file (a process that dies now leaves them for :func:`recover_bag`)."""
        with self._lock:
            return self._flushed

    @property
    def dropped(self) -> int:
        with self._lock:
            return self._dropped

    @property
    def error(self) -> str | None:
        return self._error

    @property
    def pending(self) -> int:
        """Bytes queued and not yet written."""
        with self._lock:
            return self._queued_bytes

    @property
    def closed(self) -> bool:
        return self._closed

    def set_custom_data(self, key: str, value: str) -> None:
        """Set (or replace) a ``custom_data`` entry of metadata.yaml; written when the bag closes."""
        if not isinstance(key, str) or not isinstance(value, str):
            raise TypeError(f"bag {self.path}: custom_data keys and values must be strings, got {key!r}: {value!r}")
        with self._lock:
            if self._closed:
                raise BagError(f"bag {self.path} is closed: custom_data {key!r} cannot be set any more")
            self._writer.set_custom_data(key, value)

    # -- writer thread ------------------------------------------------------------------------------
    def _run(self) -> None:
        last_flush = time.monotonic()
        dirty = False
        while True:
            try:
                item = self._queue.get(timeout=self.flush_interval)
            except queue.Empty:
                item = None
            if item is _STOP:
                break
            if item is not None:
                topic, stamp, data = item
                with self._lock:
                    self._queued_bytes -= len(data)
                    failed = self._error is not None
                if failed:
                    with self._lock:
                        self._dropped += 1
                    continue
                try:
                    self._writer.write(self._connections[topic], stamp, data)
                except Exception as exc:  # disk full, I/O error, ...: keep what was written
                    self._fail(topic, exc)
                    continue
                with self._lock:
                    self._written[topic] += 1
                dirty = True
            if dirty and time.monotonic() - last_flush >= self.flush_interval and self._error is None:
                self._flush()
                dirty = False
                last_flush = time.monotonic()

    def _fail(self, topic: str, exc: BaseException) -> None:
        with self._lock:
            self._accepting = False
            self._dropped += 1
            n = sum(self._written.values())
            self._error = (f"writing bag {self.path} failed on topic {topic} after {n} messages: "
                           f"{type(exc).__name__}: {exc}. Recording stopped; the {n} messages written before "
                           f"are kept. Free disk space (or fix the runs directory) and start a new run.")
        log.error("%s", self._error)

    def _flush(self) -> None:
        """Write the pending MCAP chunk to the file and flush it (bounded loss if the process dies)."""
        storage = getattr(self._writer, "storage", None)
        close_chunk = getattr(storage, "close_chunk", None)
        chunk = getattr(storage, "chunk", None)
        with self._lock:
            n = sum(self._written.values())
        try:
            if close_chunk is not None and chunk is not None and chunk.bio.tell():
                close_chunk()
            bio = getattr(storage, "bio", None)
            if bio is not None:
                bio.flush()
        except Exception as exc:
            self._fail("(flush)", exc)
            return
        with self._lock:
            self._flushed = n

    # -- closing --------------------------------------------------------------------------------------
    def close(self, timeout: float | None = 60.0) -> BagSummary:
        """Stop accepting, write everything queued, close the bag; idempotent (returns the same summary)."""
        with self._lock:
            if self._summary is not None:
                return self._summary
            self._accepting = False
            first = not self._closed
            self._closed = True
        if first:
            self._queue.put(_STOP)
        self._thread.join(timeout)
        if self._thread.is_alive():
            raise BagError(f"bag {self.path}: the writer did not finish within {timeout} s "
                           f"({self.pending} bytes still queued); call close() again to wait longer")
        try:
            self._writer.close()
        except Exception as exc:
            msg = (f"closing bag {self.path} failed: {type(exc).__name__}: {exc}; the chunks flushed before are "
                   f"in {self.path}, but metadata.yaml may be missing")
            self._error = f"{self._error}; {msg}" if self._error else msg
            log.error("%s", msg)
            try:
                self._writer.abort()
            except Exception:  # noqa: BLE001 - nothing more can be done
                pass
        with self._lock:
            self._summary = BagSummary(self.path, {t.name: self._written[t.name] for t in self.topics},
                                       self._dropped, self._error)
        log.debug("bag %s closed: %d messages, %d dropped", self.path, self._summary.message_count,
                 self._summary.dropped)
        return self._summary

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

