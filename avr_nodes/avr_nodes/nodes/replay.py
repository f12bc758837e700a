"""replay: feed a recorded run back through the recognition nodes and check it reproduces the run.

    replay BAG [--scenario cups] [--rate R] [--episode K]

Reads a bag recorded by the planner (or ``python -m avr_nodes.nodes.recorder``), and for every episode
in it republishes the recorded episode start, and per step the recorded move and image (the recorded
CDR bytes, unchanged) to in-process ``feature_extractor``, ``belief_fusion`` and ``termination`` nodes,
lock-step, without the simulator. It prints the planner's per-step table plus a ``match`` column: a step
matches when the replayed class probabilities equal the recorded belief's (Eq. 16) within ``--atol`` and
the termination verdict (done, reason, top class, certainty) is the same; the episode's decision is
compared with the recorded one. By default as fast as possible; ``--rate 1`` paces the steps at the
recorded rate, ``--rate 2`` twice as fast.

The nodes run in a private namespace (``/avr_replay_<pid>_<random>``), so a live graph on the same ROS domain is
not disturbed. Exit status: 0 every step and decision match, 1 a mismatch, 2 the bag or the arguments
are unusable (the message names the file and the topic).
"""
from __future__ import annotations

import argparse
import logging
import os
import sys
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from avr_interfaces import conversions as cv
from avr_interfaces import topics

from ..recording import BagError, open_bag, read_messages
from . import components

log = logging.getLogger(__name__)

DEFAULT_ATOL = 1e-6
"""Tolerance on class probabilities and certainty (float32 on the wire is exact to ~1e-7)."""
# the topics replay needs from a bag (moves only when an episode has more than one view)
NEEDED = (topics.EPISODE, topics.IMAGE, topics.BELIEF, topics.TERMINATION)


class ReplayError(RuntimeError):
    """Replay could not run a step (a node error or a silent topic)."""


# --------------------------------------------------------------------------------------------- the bag
@dataclass
class RecordedStep:
    stamp: int
    bag_ns: int  # when the step was commanded (the move's receive time, the image's for the first view)
    image: bytes  # serialized sensor_msgs/Image, as recorded
    move: bytes | None  # serialized geometry_msgs/Vector3Stamped (None for the first view)
    move_msg: Any  # the decoded move (None for the first view)
    belief: Any  # recorded sensor_msgs/PointCloud2 (None when missing)
    verdict: cv.Verdict | None
    camera_pose: Any = None  # recorded geometry_msgs/PoseStamped (ground truth), if any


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
    moves: dict[int, tuple[int, bytes, Any]] = {}
    beliefs: dict[int, Any] = {}
    verdicts: dict[int, cv.Verdict] = {}
    poses: dict[int, Any] = {}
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


# --------------------------------------------------------------------------------------------- replaying
@dataclass
class ReplayedStep:
    t: int
    stamp: int
    move: np.ndarray | None
    probabilities: np.ndarray
    recorded_probabilities: np.ndarray | None
    verdict: cv.Verdict
    recorded_verdict: cv.Verdict | None
    pose_estimate: np.ndarray | None
    true_pose: np.ndarray | None
    pose_error: float | None
    match: bool
    why: str = ""


@dataclass
class ReplayedEpisode:
    episode: int
    seed: int
    true_class: str | None
    steps: list[ReplayedStep]
    decision: cv.Verdict
    recorded_decision: cv.Decision | None
    decision_match: bool

    @property
    def match(self) -> bool:
        return self.decision_match and all(s.match for s in self.steps)


class _Source(Node):
    """Publishes the recorded messages and collects the replayed answers per stamp."""

    def __init__(self, **kw: Any) -> None:
        super().__init__("replay", **kw)
        self.cond = threading.Condition()
        self.inbox: dict[int, dict[str, Any]] = {}
        self.errors: dict[int, str] = {}
        self.current = 0  # the stamp of the step being replayed (errors with stamp 0 belong to it)
        self.pub_episode = topics.create_publisher(self, topics.EPISODE)
        self.pub_move = topics.create_publisher(self, topics.MOVE)
        self.pub_image = topics.create_publisher(self, topics.IMAGE)
        self.subs = [topics.create_subscription(self, t, self._store(t.name))
                     for t in (topics.BELIEF, topics.TERMINATION, topics.POSE_ESTIMATE)]
        self.subs.append(topics.create_subscription(self, topics.ERRORS, self._on_error))

    def _store(self, name: str) -> Callable[[Any], None]:
        def callback(msg: Any) -> None:
            try:
                stamp = cv.stamp_of(msg)
            except cv.ConversionError as err:
                self.get_logger().error(f"message on {name} without a usable stamp ignored: {err}")
                return
            with self.cond:
                self.inbox.setdefault(stamp, {})[name] = msg
                self.cond.notify_all()
        return callback

    def _on_error(self, msg: Any) -> None:
        try:
            err = cv.NodeError.from_msg(msg)
        except cv.ConversionError as bad:
            self.get_logger().error(f"unreadable message on {topics.ERRORS.name}: {bad}")
            return
        with self.cond:
            stamp = cv.stamp_to_ns(err.header) or self.current
            self.errors[stamp] = f"{err.node}: {err.message}"
            self.cond.notify_all()

    def wait(self, stamp: int, names: Sequence[str], timeout: float) -> dict[str, Any]:
        deadline = time.monotonic() + timeout
        with self.cond:
            while True:
                if stamp in self.errors:
                    raise ReplayError(f"stamp {stamp}: {self.errors[stamp]}")
                box = self.inbox.get(stamp, {})
                if all(n in box for n in names):
                    return dict(box)
                left = deadline - time.monotonic()
                if left <= 0:
                    missing = [n for n in names if n not in box]
                    raise ReplayError(f"stamp {stamp}: no message on {', '.join(missing)} within {timeout:g} s "
                                      f"(--step-timeout sets the limit)")
                self.cond.wait(min(left, 0.5))


def _probabilities(parts: components.Components, cloud: Any) -> np.ndarray:
    return parts.belief_from(cv.cloud_to_belief(cloud, parts.class_names)).class_probabilities()


def _compare(parts: components.Components, step: RecordedStep, probs: np.ndarray, verdict: cv.Verdict,
             atol: float) -> tuple[np.ndarray | None, bool, str]:
    rec_p = _probabilities(parts, step.belief) if step.belief is not None else None
    why = []
    if rec_p is None:
        why.append("no recorded belief")
    elif rec_p.shape != probs.shape or not np.allclose(probs, rec_p, rtol=0.0, atol=atol):
        diff = float(np.max(np.abs(probs - rec_p))) if rec_p.shape == probs.shape else float("inf")
        why.append(f"class probabilities differ by {diff:.3g}")
    rv = step.verdict
    if rv is None:
        why.append("no recorded verdict")
    else:
        if (rv.done, rv.reason, rv.class_name) != (verdict.done, verdict.reason, verdict.class_name):
            why.append(f"verdict {verdict.class_name}/{verdict.reason or 'go on'} != recorded "
                       f"{rv.class_name}/{rv.reason or 'go on'}")
        if abs(rv.certainty - verdict.certainty) > atol:
            why.append(f"certainty {verdict.certainty:.6f} != recorded {rv.certainty:.6f}")
    return rec_p, not why, "; ".join(why)


def replay(bag: str | Path, parts: components.Components, context: Any, *, rate: float | None = None,
           episodes: Sequence[int] | None = None, namespace: str | None = None, atol: float = DEFAULT_ATOL,
           step_timeout: float = 30.0, printer: Callable[[str], Any] = print,
           graph_namespace: str | None = None) -> list[ReplayedEpisode]:
    """Replay the bag through in-process feature_extractor/belief_fusion/termination nodes on ``context``."""
    from rclpy.executors import MultiThreadedExecutor

    from .belief_fusion import BeliefFusionNode
    from .feature_extractor import FeatureExtractorNode
    from .planner import TABLE_HEADER, StepRecord, format_step
    from .termination import TerminationNode

    if rate is not None and not (np.isfinite(rate) and rate > 0):
        raise ValueError(f"replay: rate must be a positive factor (1 = recorded rate), got {rate}")
    if not atol >= 0:
        raise ValueError(f"replay: atol must be >= 0, got {atol}")
    recorded, _names = load_recording(bag, namespace)
    if episodes is not None:
        known = [e.start.episode for e in recorded]
        unknown = [k for k in episodes if k not in known]
        if unknown:
            raise ValueError(f"replay: episode(s) {unknown} not in bag {bag} (it has {known})")
        recorded = [e for e in recorded if e.start.episode in set(episodes)]
    ns = graph_namespace or f"/avr_replay_{os.getpid()}_{uuid.uuid4().hex[:6]}"
    nodes: list[Node] = [FeatureExtractorNode(parts, context=context, namespace=ns),
                         BeliefFusionNode(parts, context=context, namespace=ns),
                         TerminationNode(parts, context=context, namespace=ns)]
    source = _Source(context=context, namespace=ns)
    executor = MultiThreadedExecutor(context=context)
    for n in [*nodes, source]:
        executor.add_node(n)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    results: list[ReplayedEpisode] = []
    try:
        deadline = time.monotonic() + step_timeout
        while not (source.pub_episode.get_subscription_count() >= 2 and source.pub_image.get_subscription_count() >= 1
                   and source.pub_move.get_subscription_count() >= 1
                   and all(source.count_publishers(s.topic_name) >= 1 for s in source.subs[:3])):
            if time.monotonic() > deadline:
                raise ReplayError(f"the replay nodes did not connect within {step_timeout:g} s")
            time.sleep(0.02)
        t0_wall = time.monotonic()
        t0_bag = recorded[0].steps[0].bag_ns
        for rec in recorded:
            results.append(_replay_episode(rec, parts, source, rate, t0_wall, t0_bag, atol, step_timeout, printer,
                                           TABLE_HEADER, StepRecord, format_step))
    finally:
        executor.shutdown()
        spinner.join(timeout=5)
        for n in [*nodes, source]:
            n.destroy_node()
    if len(results) > 1:
        ok = sum(r.match for r in results)
        printer(f"\nreplay: {ok} of {len(results)} episodes match the recording")
    return results


def _replay_episode(rec: RecordedEpisode, parts: components.Components, source: _Source, rate: float | None,
                    t0_wall: float, t0_bag: int, atol: float, step_timeout: float, printer: Callable[[str], Any],
                    table_header: str, step_record: Any, format_step: Any) -> ReplayedEpisode:
    space = parts.space
    source.pub_episode.publish(rec.start_raw)
    if not source.pub_episode.wait_for_all_acked(Duration(seconds=step_timeout)):
        raise ReplayError(f"episode {rec.start.episode}: the episode start was not acknowledged within "
                          f"{step_timeout:g} s")
    true_class = rec.true_class or "?"
    printer(f"\nreplay of episode {rec.start.episode} (seed {rec.start.seed}, {rec.start.mode}): true class "
            f"{true_class}, {len(rec.steps)} recorded views")
    printer(f"{table_header}  match")
    steps: list[ReplayedStep] = []
    verdict: cv.Verdict | None = None
    for i, step in enumerate(rec.steps):
        if rate is not None:
            wait = t0_wall + (step.bag_ns - t0_bag) / 1e9 / rate - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        move = cv.msg_to_move(step.move_msg, space.dims) if step.move_msg is not None else None
        with source.cond:
            source.current = step.stamp
        if step.move is not None:
            source.pub_move.publish(step.move)
        source.pub_image.publish(step.image)
        box = source.wait(step.stamp, [topics.BELIEF.name, topics.TERMINATION.name, topics.POSE_ESTIMATE.name],
                          step_timeout)
        verdict = cv.Verdict.from_msg(box[topics.TERMINATION.name])
        probs = _probabilities(parts, box[topics.BELIEF.name])
        rec_p, ok, why = _compare(parts, step, probs, verdict, atol)
        est = cv.pose_msg_to_viewpoint(box[topics.POSE_ESTIMATE.name], space.dims)
        true = cv.pose_msg_to_viewpoint(step.camera_pose, space.dims) if step.camera_pose is not None else None
        err = float(np.linalg.norm(space.difference(est, true))) if true is not None else None
        steps.append(ReplayedStep(i + 1, step.stamp, move, probs, rec_p, verdict, step.verdict, est, true, err, ok,
                                  why))
        row = step_record(t=i + 1, move=move, top_class=verdict.class_name, certainty=verdict.certainty,
                          probabilities=probs, belief=None, pose_estimate=est, true_pose=true, pose_error=err,
                          stamp=step.stamp)
        printer(f"{format_step(row, true_class)}  {'yes' if ok else 'NO: ' + why}")
    assert verdict is not None
    d = rec.decision
    if d is None:
        decision_ok = False
        text = "no recorded decision"
    else:
        decision_ok = (d.class_name == verdict.class_name and d.views == len(steps) and d.reason == verdict.reason
                       and abs(d.certainty - verdict.certainty) <= atol)
        text = f"recorded {d.class_name} (certainty {d.certainty:.3f}, {d.reason}) after {d.views} views"
    printer(f"decision: {verdict.class_name} (certainty {verdict.certainty:.3f}, {verdict.reason or 'not done'}) "
            f"after {len(steps)} views -- {text}: {'match' if decision_ok else 'MISMATCH'}")
    return ReplayedEpisode(rec.start.episode, rec.start.seed, rec.true_class, steps, verdict, d, decision_ok)


# --------------------------------------------------------------------------------------------- command line
def _parse(argv: Sequence[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="replay", description=(__doc__ or "").splitlines()[0])
    p.add_argument("bag", type=Path, help="bag directory (holding metadata.yaml and the .mcap file)")
    p.add_argument("--scenario", default=None,
                   help="scenario of the run (default: the one the bag names in its custom data, else cups)")
    p.add_argument("--rate", type=float, default=None,
                   help="pace the steps at this factor of the recorded rate (1 = recorded rate); default: as fast "
                        "as possible")
    p.add_argument("--episode", type=int, action="append", default=None, help="replay only this episode (repeatable)")
    p.add_argument("--namespace", default=None, help="namespace of the recorded avr topics (default: detected)")
    p.add_argument("--atol", type=float, default=DEFAULT_ATOL, help=f"tolerance (default {DEFAULT_ATOL:g})")
    p.add_argument("--step-timeout", type=float, default=30.0, help="seconds to wait for each replayed step")
    ns = p.parse_args(argv)
    if ns.rate is not None and not (np.isfinite(ns.rate) and ns.rate > 0):
        p.error(f"--rate must be a positive factor (1 = recorded rate), got {ns.rate}")
    if not ns.atol >= 0:
        p.error(f"--atol must be >= 0, got {ns.atol}")
    if not ns.step_timeout > 0:
        p.error(f"--step-timeout must be > 0 seconds, got {ns.step_timeout}")
    return ns


def main(argv: Sequence[str] | None = None) -> int:
    import rclpy

    from .common import ensure_local_discovery

    ns = _parse(list(sys.argv[1:] if argv is None else argv))
    ensure_local_discovery()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        info = open_bag(ns.bag)
        scenario = ns.scenario or info.custom_data.get("scenario") or "cups"
        load_recording(ns.bag, ns.namespace)  # fail on a bad bag before loading the model
    except BagError as err:
        print(f"replay: {err}", file=sys.stderr)
        return 2
    print(f"replay: bag {ns.bag} ({info.message_count} messages), scenario '{scenario}', "
          f"{'as fast as possible' if ns.rate is None else f'rate x{ns.rate:g}'}", flush=True)
    try:
        parts = components.load(scenario)
    except (OSError, ValueError) as err:
        print(f"replay: cannot load scenario {scenario!r} (give the run's scenario with --scenario): {err}",
              file=sys.stderr)
        return 2
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        results = replay(ns.bag, parts, context, rate=ns.rate, episodes=ns.episode, namespace=ns.namespace,
                         atol=ns.atol, step_timeout=ns.step_timeout)
    except (BagError, ValueError) as err:
        print(f"replay: {err}", file=sys.stderr)
        return 2
    except ReplayError as err:
        print(f"replay: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    finally:
        context.try_shutdown()
    return 0 if all(r.match for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
