"""Recorded runs: rosbag2 bags with MCAP storage, written and read with the ``rosbags`` library.

ROS-free (no rclpy, no message packages): the rclpy side is :mod:`avr_nodes.nodes.recorder`, which
subscribes with ``raw=True`` and hands the serialized CDR bytes to a :class:`BagWriter`.

A bag is a directory ``<runs_dir>/<UTC time>_<scenario>/`` (see :func:`default_bag_path`) holding
``metadata.yaml`` and one ``.mcap`` file: rosbag2 format version 9, storage identifier ``mcap``, message
types and RIHS01 type hashes from the ROS 2 Jazzy typestore, so ``ros2 bag info`` / ``ros2 bag play`` on
a ROS 2 install read it, and so do the ``mcap`` tools.

Writing never blocks the caller: :meth:`BagWriter.put` appends to a queue that a writer thread drains.
Every message that cannot be written is counted (``dropped``); a write error (disk full, I/O error)
stops the writer, is reported (``error``) and the bag is closed so that everything written before it
stays readable. The writer thread closes the pending MCAP chunk and flushes the file every
``flush_interval`` seconds, so a run that dies without closing loses at most that much.

Reading (:func:`open_bag`, :func:`read_messages`) checks the bag and raises :class:`BagError` naming the
file and the topic when the bag is missing, truncated, corrupt or lacks a needed topic.
"""
from __future__ import annotations

import logging
import queue
import re
import threading
import time
from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer, WriterError
from rosbags.typesys import Stores, get_typestore

log = logging.getLogger(__name__)

BAG_VERSION: Literal[9] = 9
"""rosbag2 metadata version written (the version of ROS 2 Jazzy's rosbag2)."""
STORAGE_ID = "mcap"
TYPESTORE = Stores.ROS2_JAZZY
DEFAULT_RUNS_DIR = Path("runs")
"""Default runs directory (relative to the working directory): ``./runs``."""
DEFAULT_MAX_QUEUE_BYTES = 512 * 2**20
"""Bytes the writer queue may hold before :meth:`BagWriter.put` drops (and counts) messages."""
DEFAULT_FLUSH_INTERVAL = 1.0
"""Seconds between chunk flushes of the writer thread."""

_STOP = object()


class BagError(RuntimeError):
    """A bag cannot be read or written; the message names the file (and topic) and what to do."""


@lru_cache(maxsize=1)
def typestore() -> Any:
    """The message typestore matching ROS 2 Jazzy (definitions and RIHS01 hashes)."""
    return get_typestore(TYPESTORE)


# --------------------------------------------------------------------------------------------- naming

_SAFE = re.compile(r"[^A-Za-z0-9_.-]+")


def default_bag_path(runs_dir: str | Path = DEFAULT_RUNS_DIR, scenario: str = "run",
                     now: datetime | None = None) -> Path:
    """``<runs_dir>/<YYYYmmddTHHMMSS_ffffffZ>_<scenario>``: one new bag directory per run.

    The time is UTC; the scenario name (a scenario file: its stem) is reduced to ``[A-Za-z0-9_.-]``. If the directory exists
    already (two runs in the same microsecond), a counter is appended. The directory is not created.
    """
    if not str(scenario).strip():
        raise ValueError("default_bag_path: scenario must be a non-empty name, e.g. 'cups'")
    stamp = (now or datetime.now(UTC)).astimezone(UTC).strftime("%Y%m%dT%H%M%S_%fZ")
    label = str(scenario).strip()
    if "/" in label or label.endswith((".yaml", ".yml")):  # a scenario file: its name without the suffix
        label = Path(label).stem
    name = f"{stamp}_{_SAFE.sub('-', label).strip('-') or 'run'}"
    path = Path(runs_dir) / name
    n = 2
    while path.exists():
        path = Path(runs_dir) / f"{name}_{n}"
        n += 1
    return path


# ---------------------------------------------------------------------------------------------- writing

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
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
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


# ---------------------------------------------------------------------------------------------- reading

@dataclass(frozen=True)
class BagTopic:
    name: str
    type_name: str
    message_count: int


@dataclass
class BagInfo:
    """The contents of a bag as its metadata describes them."""

    path: Path
    storage: str
    message_count: int
    start_ns: int
    duration_ns: int
    topics: dict[str, BagTopic] = field(default_factory=dict)
    custom_data: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: topic, ROS type name, bag (receive) time in ns and the CDR bytes."""

    topic: str
    type_name: str
    timestamp_ns: int
    data: bytes

    def decode(self) -> Any:
        """The message as a rosbags dataclass (ROS-free)."""
        return typestore().deserialize_cdr(self.data, self.type_name)


def _bag_files(path: Path) -> str:
    files = sorted(str(p) for p in path.glob("*.mcap")) + sorted(str(p) for p in path.glob("*.db3"))
    return "file " + ", ".join(files) if files else "no storage file"


def _open_reader(path: str | Path) -> Reader:
    path = Path(path)
    if not path.exists():
        raise BagError(f"bag {path} does not exist: give the bag directory (the one holding metadata.yaml)")
    if path.is_file():
        raise BagError(f"bag {path} is a file: give the bag directory that holds metadata.yaml and {path.name}")
    if not (path / "metadata.yaml").is_file():
        raise BagError(f"bag {path}: metadata.yaml is missing ({_bag_files(path)}); the run was not closed "
                       f"properly (avr_nodes.recording.recover_bag rescues the messages it flushed) or this is not "
                       f"a rosbag2 bag directory")
    try:
        reader = Reader(path)
        reader.open()
    except (ReaderError, OSError, ValueError, KeyError, IndexError, TypeError) as exc:
        raise BagError(f"bag {path} cannot be opened ({_bag_files(path)}): {type(exc).__name__}: {exc}; the bag "
                       f"is truncated or corrupt") from exc
    except Exception as exc:  # rosbags raises various errors on garbage input
        raise BagError(f"bag {path} cannot be opened ({_bag_files(path)}): {type(exc).__name__}: {exc}; the bag "
                       f"is truncated or corrupt") from exc
    return reader


def open_bag(path: str | Path, required_topics: Iterable[str] = ()) -> BagInfo:
    """Open a bag, check it holds every required topic (with messages) and return its :class:`BagInfo`."""
    reader = _open_reader(path)
    try:
        topics = {name: BagTopic(name, t.msgtype or "", int(t.msgcount)) for name, t in reader.topics.items()}
        meta = getattr(reader.storage, "metadata", None)
        custom = dict(getattr(meta, "custom", None) or {})
        storage = "mcap" if list(Path(path).glob("*.mcap")) else "sqlite3"
        info = BagInfo(Path(path), storage, int(reader.message_count),
                       int(reader.start_time) if reader.message_count else 0,
                       int(reader.duration) if reader.message_count else 0, topics, custom)
    finally:
        reader.close()
    check_topics(info, required_topics)
    return info


def check_topics(info: BagInfo, required_topics: Iterable[str]) -> None:
    """Raise :class:`BagError` naming the bag and each required topic it lacks or holds no message of."""
    missing = [t for t in required_topics if t not in info.topics]
    empty = [t for t in required_topics if t in info.topics and info.topics[t].message_count == 0]
    if missing or empty:
        parts = []
        if missing:
            parts.append(f"topic(s) {', '.join(missing)} missing")
        if empty:
            parts.append(f"topic(s) {', '.join(empty)} hold no message")
        raise BagError(f"bag {info.path}: {'; '.join(parts)} (it has {sorted(info.topics)}); record the run with "
                       f"every topic of the loop")


def read_messages(path: str | Path, topics: Iterable[str] | None = None,
                  required_topics: Iterable[str] = ()) -> Iterator[BagMessage]:
    """Every message of the bag (of ``topics``, all when None) in time order.

    Raises :class:`BagError` when the bag is missing, truncated or corrupt (naming the file and the
    topic being read) or lacks a required topic; at the end the count per topic is checked against
    metadata.yaml, so silently lost data is an error too.
    """
    path = Path(path)
    required = list(required_topics)
    info = open_bag(path, required)
    wanted = set(info.topics) if topics is None else set(topics)
    reader = _open_reader(path)
    counts: Counter[str] = Counter()
    current = "(none)"
    try:
        conns = [c for c in reader.connections if c.topic in wanted]
        it = reader.messages(connections=conns)
        while True:
            try:
                conn, stamp, data = next(it)
            except StopIteration:
                break
            except BagError:
                raise
            except Exception as exc:
                raise BagError(f"bag {path} ({_bag_files(path)}) is truncated or corrupt: reading failed after "
                               f"{sum(counts.values())} messages (last topic {current}): "
                               f"{type(exc).__name__}: {exc}") from exc
            current = conn.topic
            counts[conn.topic] += 1
            yield BagMessage(conn.topic, conn.msgtype, int(stamp), bytes(data))
    finally:
        reader.close()
    for name in sorted(wanted & set(info.topics)):
        if counts[name] != info.topics[name].message_count:
            raise BagError(f"bag {path} ({_bag_files(path)}) is truncated or corrupt: topic {name} has "
                           f"{counts[name]} messages but metadata.yaml says {info.topics[name].message_count}")


def message_counts(path: str | Path) -> dict[str, int]:
    """Messages per topic actually stored in the bag (reads every message)."""
    counts: Counter[str] = Counter(m.topic for m in read_messages(path))
    return dict(counts)


def recover_bag(path: str | Path, output: str | Path | None = None) -> BagSummary:
    """Rescue an unclosed bag (process killed, no metadata.yaml or MCAP summary) into a new, closed bag.

    Reads the MCAP file record by record (chunk checksums checked) up to the first incomplete or corrupt
    record and writes every complete message to ``output`` (default ``<path>_recovered``) with the same
    topics, types and QoS. The original is left untouched.
    """
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader
    from rosbags.rosbag2.metadata import parse_qos

    src = Path(path)
    files = sorted(src.glob("*.mcap")) if src.is_dir() else [src]
    if not files or not files[0].is_file():
        raise BagError(f"recover_bag: no .mcap file in {src}")
    dst = Path(output) if output is not None else src.with_name(src.name + "_recovered")
    schemas: dict[int, str] = {}
    channels: dict[int, TopicSpec] = {}
    messages: list[tuple[int, int, bytes]] = []
    stopped = ""
    with files[0].open("rb") as f:
        try:
            for rec in StreamReader(f, validate_crcs=True).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec.name
                elif isinstance(rec, Channel):
                    qos = parse_qos(rec.metadata.get("offered_qos_profiles", ""))
                    q = qos[0] if qos else None
                    channels[rec.id] = TopicSpec(
                        rec.topic, schemas.get(rec.schema_id, ""),
                        "best_effort" if q is not None and q.reliability == QosReliability.BEST_EFFORT else "reliable",
                        "transient_local" if q is not None and q.durability == QosDurability.TRANSIENT_LOCAL
                        else "volatile",
                        int(q.depth) if q is not None and q.depth else 10)
                elif isinstance(rec, Message):
                    messages.append((rec.channel_id, rec.log_time, bytes(rec.data)))
        except Exception as exc:  # the end of what was flushed: truncated or torn record
            stopped = f"{type(exc).__name__}: {exc}"
    if not channels:
        raise BagError(f"recover_bag: {files[0]} holds no complete channel record ({stopped or 'empty'}); "
                       f"nothing to recover")
    size = sum(len(m[2]) for m in messages) + 1
    with BagWriter(dst, list(channels.values()), custom_data={"recovered_from": str(files[0])},
                   max_queue_bytes=size) as w:
        for cid, stamp, data in messages:
            if cid in channels:
                w.put(channels[cid].name, stamp, data)
    summary = w.close()
    log.info("recovered %d messages from %s into %s (%s)", summary.message_count, files[0], dst,
             stopped or "file complete")
    return summary
