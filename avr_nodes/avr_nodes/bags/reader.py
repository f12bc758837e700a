"""Reading a bag: :func:`open_bag` (what it holds), :func:`read_messages` (every message, checked).

Both check the bag and raise :class:`~avr_nodes.bags.layout.BagError` naming the file and the topic when
the bag is missing, truncated, corrupt or lacks a needed topic. ROS-free.
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from rosbags.rosbag2 import Reader, ReaderError

from .layout import BagError, typestore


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

    def decode(self) -> object:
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
                       f"properly (avr_nodes.bags.recover_bag rescues the messages it flushed) or this is not "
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
