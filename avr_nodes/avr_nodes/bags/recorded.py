"""A recorded run as replay needs it: per episode the start, and per step the move, the image and the answers.

:func:`load_recording` reads a bag the planner recorded (or ``python -m avr_nodes.bags.recorder``) and
groups its messages by capture stamp into :class:`RecordedEpisode` s; a bag that lacks what replay needs
raises :class:`~avr_nodes.bags.layout.BagError` naming the file and the topic.
"""
from __future__ import annotations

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
    for m in read_messages(path, topics=list(by_full), required_topics=required):
        t = by_full[m.topic]
        try:
            msg = deserialize_message(m.data, t.msg_type)
            if t is topics.EPISODE:
                episodes.append((cv.EpisodeStart.from_msg(msg), m.data))
            elif t is topics.IMAGE:
                images[cv.stamp_to_ns(msg.header)] = (m.timestamp_ns, m.data)
            elif t is topics.MOVE:
                moves[cv.stamp_to_ns(msg.header)] = (m.timestamp_ns, m.data, msg)
            elif t is topics.BELIEF:
                beliefs[cv.stamp_to_ns(msg.header)] = msg
            elif t is topics.TERMINATION:
                v = cv.Verdict.from_msg(msg)
                verdicts[cv.stamp_to_ns(v.header)] = v
            elif t is topics.CAMERA_POSE:
                poses[cv.stamp_to_ns(msg.header)] = msg
            elif t is topics.SIM_RESET:
                r = cv.ResetRequest.from_msg(msg)
                resets[cv.stamp_to_ns(r.header)] = r
            elif t is topics.DECISION:
                decisions.append(cv.Decision.from_msg(msg))
        except Exception as exc:  # a message that does not decode: the bag is corrupt
            raise BagError(f"bag {path}: a message on {m.topic} (bag time {m.timestamp_ns}) cannot be decoded as "
                           f"{t.type_name}: {type(exc).__name__}: {exc}") from exc

    episodes.sort(key=lambda e: cv.stamp_to_ns(e[0].header))
    starts = [cv.stamp_to_ns(e.header) for e, _ in episodes]
    out: list[RecordedEpisode] = []
    for k, (ep, raw) in enumerate(episodes):
        lo, hi = starts[k], (starts[k + 1] if k + 1 < len(starts) else None)
        stamps = sorted(s for s in images if s >= lo and (hi is None or s < hi))
        rec = RecordedEpisode(ep, raw)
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
        if lo in resets:
            rec.true_class = resets[lo].object
        elif rec.decision is not None:
            rec.true_class = rec.decision.true_class
        out.append(rec)
    if not out:
        raise BagError(f"bag {path}: no episode start on {name[topics.EPISODE.name]}")
    return out, name
