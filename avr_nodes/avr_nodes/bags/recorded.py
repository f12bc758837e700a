"""A recorded run as replay needs it: per episode the start, and per step the move, the image and the answers.

:func:`load_recording` reads a bag the planner recorded (or ``python -m avr_nodes.bags.recorder``) and
groups its messages by capture stamp into :class:`RecordedEpisode` s; a bag that lacks what replay needs
raises :class:`~avr_nodes.bags.layout.BagError` naming the file and the topic.

A bag recorded while someone flooded the graph holds messages that were no part of any step: payloads the
nodes refused (they do not convert), images of stamps nobody asked for (no move, no verdict), second copies of
a stamp. Those are skipped and counted per episode (``RecordedEpisode.skipped``; payloads that do not convert,
which carry no usable stamp, on the first episode), not taken for a sign that the bag is incomplete; the first
message per stamp and topic is the one kept, as the planner keeps it.

The true class of an episode is the object the simulator was told to place (the reset request's), else the
recorded decision's. A bag the planner recorded in ``recognize`` mode (its ``custom_data["mode"]``: operation, no
ground truth) has none, although the reset request names an object (the simulator's placement is no knowledge of a
real cell); a bag without the entry (older recordings) is read as before.
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from geometry_msgs.msg import PoseStamped, Vector3Stamped
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import PointCloud2

from avr_interfaces import conversions as cv
from avr_interfaces import topics

from .layout import BagError
from .reader import open_bag, read_messages

# the topics replay needs from a bag (moves only when an episode has more than one view)
NEEDED = (topics.EPISODE, topics.IMAGE, topics.BELIEF, topics.TERMINATION)
#: the planner's modes (the bag's custom_data "mode") whose episodes have no true class
NO_GROUND_TRUTH_MODES = ("recognize",)


@dataclass
class RecordedStep:
    stamp: int
    bag_ns: int  # when the step was commanded (the move's receive time, the image's for the first view)
    image: bytes  # serialized sensor_msgs/Image, as recorded
    move: bytes | None  # serialized geometry_msgs/Vector3Stamped (None for the first view)
    move_msg: Vector3Stamped | None  # the decoded move (None for the first view)
    belief: PointCloud2 | None  # recorded sensor_msgs/PointCloud2 (None when missing)
    verdict: cv.Verdict | None
    camera_pose: PoseStamped | None = None  # recorded geometry_msgs/PoseStamped (ground truth), if any


@dataclass
class RecordedEpisode:
    start: cv.EpisodeStart
    start_raw: bytes
    steps: list[RecordedStep] = field(default_factory=list)
    decision: cv.Decision | None = None
    true_class: str | None = None
    #: recorded messages replay does not use, by what they were ("unsolicited image on /avr/image": 4998)
    skipped: Counter[str] = field(default_factory=Counter)


def _find_prefix(path: Path, names: Sequence[str], namespace: str | None) -> str:
    """The namespace prefix of the avr topics in the bag ('/' or '/r1/')."""
    if namespace is not None:
        ns = "/" + namespace.strip("/")
        return ns + "/" if ns != "/" else "/"
    suffix = "/" + topics.EPISODE.name
    prefixes = sorted({n[: -len(topics.EPISODE.name)] for n in names if n.endswith(suffix) or n == suffix})
    if not prefixes:
        raise BagError(f"bag {path}: topic /{topics.EPISODE.name} missing (it has {sorted(names)}); replay needs a bag "
                       f"recorded with every topic of the loop")
    if len(prefixes) > 1:
        raise BagError(f"bag {path} holds the avr topics of several namespaces {prefixes}: choose one with --namespace")
    return prefixes[0]


def load_recording(bag: str | Path, namespace: str | None = None) -> tuple[list[RecordedEpisode], dict[str, str]]:
    """The episodes of a bag with their steps; raises BagError naming the file and the topic on a bad bag."""
    path = Path(bag)
    info = open_bag(path)
    prefix = _find_prefix(path, list(info.topics), namespace)
    name = {t.name: prefix + t.name for t in topics.TOPICS}
    required = [name[t.name] for t in NEEDED]
    open_bag(path, required)  # clear error naming the missing topic

    episodes: list[tuple[cv.EpisodeStart, bytes]] = []
    images: dict[int, tuple[int, bytes]] = {}
    moves: dict[int, tuple[int, bytes, Vector3Stamped]] = {}
    beliefs: dict[int, PointCloud2] = {}
    verdicts: dict[int, cv.Verdict] = {}
    poses: dict[int, PoseStamped] = {}
    resets: dict[int, cv.ResetRequest] = {}
    decisions: list[cv.Decision] = []
    by_full = {prefix + t.name: t for t in topics.TOPICS}
    unreadable: Counter[str] = Counter()
    for m in read_messages(path, topics=list(by_full), required_topics=required):
        t = by_full[m.topic]
        try:
            msg = deserialize_message(m.data, t.msg_type)
        except Exception as exc:  # not even the message type: the bag is corrupt
            raise BagError(f"bag {path}: a message on {m.topic} (bag time {m.timestamp_ns}) cannot be decoded as "
                           f"{t.type_name}: {type(exc).__name__}: {exc}") from exc
        try:
            if t is topics.EPISODE:
                episodes.append((cv.EpisodeStart.from_msg(msg), m.data))
            elif t is topics.IMAGE:
                images.setdefault(cv.stamp_to_ns(msg.header), (m.timestamp_ns, m.data))
            elif t is topics.MOVE:
                moves.setdefault(cv.stamp_to_ns(msg.header), (m.timestamp_ns, m.data, msg))
            elif t is topics.BELIEF:
                beliefs.setdefault(cv.stamp_to_ns(msg.header), msg)
            elif t is topics.TERMINATION:
                v = cv.Verdict.from_msg(msg)
                verdicts.setdefault(cv.stamp_to_ns(v.header), v)
            elif t is topics.CAMERA_POSE:
                poses.setdefault(cv.stamp_to_ns(msg.header), msg)
            elif t is topics.SIM_RESET:
                r = cv.ResetRequest.from_msg(msg)
                resets.setdefault(cv.stamp_to_ns(r.header), r)
            elif t is topics.DECISION:
                decisions.append(cv.Decision.from_msg(msg))
        except cv.ConversionError:  # a payload the nodes refused when it was sent (recorded as it came): skipped
            unreadable[f"unreadable message on {m.topic}"] += 1

    episodes.sort(key=lambda e: cv.stamp_to_ns(e[0].header))
    starts = [cv.stamp_to_ns(e.header) for e, _ in episodes]
    out: list[RecordedEpisode] = []
    for k, (ep, raw) in enumerate(episodes):
        lo, hi = starts[k], (starts[k + 1] if k + 1 < len(starts) else None)
        stamps = sorted(s for s in images if s >= lo and (hi is None or s < hi))
        rec = RecordedEpisode(ep, raw)
        if k == 0:
            rec.skipped.update(unreadable)
        # a capture of the episode is its first (the episode start's stamp) or one the planner moved for; an image
        # of any other stamp that nothing answered (no verdict) was no part of the episode (a flood, a stray)
        unsolicited = [s for s in stamps if s != lo and s not in moves and s not in verdicts]
        if unsolicited:
            rec.skipped[f"unsolicited image on {name[topics.IMAGE.name]}"] += len(unsolicited)
            stamps = [s for s in stamps if s not in set(unsolicited)]
        if not stamps or stamps[0] != lo:
            raise BagError(f"bag {path}: episode {ep.episode} (stamp {lo}) has no image on {name[topics.IMAGE.name]} "
                           f"for its first capture; the bag is incomplete")
        for i, s in enumerate(stamps):
            if i > 0 and s not in moves:
                raise BagError(f"bag {path}: episode {ep.episode}, view {i + 1} (stamp {s}): no message on "
                               f"{name[topics.MOVE.name]} with that stamp; the bag is incomplete")
            bag_ns, image = images[s]
            move = moves.get(s) if i > 0 else None
            rec.steps.append(RecordedStep(
                stamp=s, bag_ns=move[0] if move else bag_ns, image=image, move=move[1] if move else None,
                move_msg=move[2] if move else None, belief=beliefs.get(s), verdict=verdicts.get(s),
                camera_pose=poses.get(s)))
        last = stamps[-1]
        rec.decision = next((d for d in decisions if cv.stamp_to_ns(d.header) == last and d.episode == ep.episode), None)
        if info.custom_data.get("mode") in NO_GROUND_TRUTH_MODES:
            rec.true_class = None
        elif lo in resets:
            rec.true_class = resets[lo].object
        elif rec.decision is not None:
            rec.true_class = rec.decision.true_class
        out.append(rec)
    if not out:
        raise BagError(f"bag {path}: no episode start on {name[topics.EPISODE.name]}")
    return out, name
