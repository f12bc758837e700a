"""replay: feed a recorded run back through the recognition nodes and check it reproduces the run.

    replay BAG [--scenario cups] [--rate R] [--episode K]

Reads a bag recorded by the planner (or ``python -m avr_nodes.bags.recorder``), and for every episode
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
import json
import logging
import os
import shlex
import sys
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, cast

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.core.params import CommandParser
from avr_nodes.core.scenario import Scenario
from avr_nodes.nodes import components
from avr_nodes.nodes.belief_fusion import BeliefFusionNode
from avr_nodes.nodes.common import cloud_belief, ensure_local_discovery
from avr_nodes.nodes.feature_extractor import FeatureExtractorNode
from avr_nodes.nodes.inbox import StepFailed, StepInbox, StepTimedOut
from avr_nodes.nodes.planner.report import STOP_REASONS, TABLE_HEADER, Printer, format_row, views_text
from avr_nodes.nodes.termination import TerminationNode

from .layout import BagError
from .reader import open_bag
from .recorded import RecordedEpisode, RecordedStep, load_recording

log = logging.getLogger(__name__)

DEFAULT_ATOL = 1e-6
"""Tolerance on class probabilities and certainty (float32 on the wire is exact to ~1e-7)."""


class ReplayError(RuntimeError):
    """Replay could not run a step (a node error or a silent topic)."""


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
    """Publishes the recorded messages and collects the replayed answers of the open step."""

    def __init__(self, **kw: Any) -> None:
        super().__init__("replay", **kw)
        self.inbox = StepInbox()
        self.pub_episode = topics.create_publisher(self, topics.EPISODE)
        self.pub_move = topics.create_publisher(self, topics.MOVE)
        self.pub_image = topics.create_publisher(self, topics.IMAGE)
        self.subs = [topics.create_subscription(self, t, self._store(t.name))
                     for t in (topics.BELIEF, topics.TERMINATION, topics.POSE_ESTIMATE)]
        self.subs.append(topics.create_subscription(self, topics.ERRORS, self._on_error))

    def _store(self, name: str) -> Callable[[object], None]:
        def callback(msg: object) -> None:
            try:
                stamp = cv.stamp_of(msg)
            except cv.ConversionError as err:
                self.get_logger().error(f"message on {name} without a usable stamp ignored: {err}")
                return
            self.inbox.put(stamp, name, msg)
        return callback

    def _on_error(self, msg: String) -> None:
        try:
            err = cv.NodeError.from_msg(msg)
        except cv.ConversionError as bad:
            self.get_logger().error(f"unreadable message on {topics.ERRORS.name}: {bad}")
            return
        self.inbox.fail(cv.stamp_to_ns(err.header), f"{err.node}: {err.message}")  # stamp 0: no step

    def wait(self, stamp: int, names: Sequence[str], timeout: float) -> dict[str, object]:
        try:
            return self.inbox.wait(stamp, names, timeout)
        except StepFailed as failed:
            raise ReplayError(f"stamp {stamp}: {failed.reason}") from None
        except StepTimedOut as late:
            missing = [n for n in names if n not in late.received]
            raise ReplayError(f"stamp {stamp}: no message on {', '.join(missing)} within {timeout:g} s "
                              f"(--step-timeout sets the limit)") from None


def _probabilities(parts: components.Components, cloud: PointCloud2) -> np.ndarray:
    return cloud_belief(parts, cloud).class_probabilities()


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


@dataclass(frozen=True)
class _Pace:
    """How one replay runs: the pace (``rate`` x the recorded one from the first step, None: as fast as
    possible), the tolerance of the comparisons and the time each step may take."""

    rate: float | None
    atol: float
    step_timeout: float
    t0_wall: float = 0.0  # monotonic time of the first replayed step
    t0_bag: int = 0  # bag time of the first recorded step (ns)

    def wait_for(self, bag_ns: int) -> None:
        """Sleep until the recorded step at bag time ``bag_ns`` is due (no-op as fast as possible)."""
        if self.rate is not None:
            wait = self.t0_wall + (bag_ns - self.t0_bag) / 1e9 / self.rate - time.monotonic()
            if wait > 0:
                time.sleep(wait)


def replay(bag: str | Path, parts: components.Components, context: Context, *, rate: float | None = None,
           episodes: Sequence[int] | None = None, namespace: str | None = None, atol: float = DEFAULT_ATOL,
           step_timeout: float = 30.0, printer: Printer = print,
           graph_namespace: str | None = None) -> list[ReplayedEpisode]:
    """Replay the bag through in-process feature_extractor/belief_fusion/termination nodes on ``context``."""
    from avr_nodes.nodes.planner.bringup import GraphSpinner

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
    spinner = GraphSpinner(context, [*nodes, source]).start()  # the graph's one executor (planner.bringup)
    results: list[ReplayedEpisode] = []
    try:
        deadline = time.monotonic() + step_timeout
        while not (source.pub_episode.get_subscription_count() >= 2 and source.pub_image.get_subscription_count() >= 1
                   and source.pub_move.get_subscription_count() >= 1
                   and all(source.count_publishers(s.topic_name) >= 1 for s in source.subs[:3])):
            if time.monotonic() > deadline:
                raise ReplayError(f"the replay nodes did not connect within {step_timeout:g} s")
            time.sleep(0.02)
        pace = _Pace(rate, atol, step_timeout, time.monotonic(), recorded[0].steps[0].bag_ns)
        for rec in recorded:
            results.append(_replay_episode(rec, parts, source, pace, printer))
    finally:
        spinner.stop()
        for n in [*nodes, source]:
            n.destroy_node()
    if len(results) > 1:
        ok = sum(r.match for r in results)
        printer(f"\nreplay: {ok} of {len(results)} episodes match the recording")
    return results


def _replay_episode(rec: RecordedEpisode, parts: components.Components, source: _Source, pace: _Pace,
                    printer: Printer) -> ReplayedEpisode:
    space = parts.space
    source.inbox.open(rec.steps[0].stamp)  # a node's error about the episode start is its first capture's
    # without the recorded planner's fingerprints: a replay compares nodes of other settings with the recording
    # instead of having them refuse the episode (an old bag's start has none: its bytes go out unchanged)
    source.pub_episode.publish(replace(rec.start, fingerprints={}).to_msg() if rec.start.fingerprints
                               else rec.start_raw)
    if not source.pub_episode.wait_for_all_acked(Duration(seconds=pace.step_timeout)):
        raise ReplayError(f"episode {rec.start.episode}: the episode start was not acknowledged within "
                          f"{pace.step_timeout:g} s")
    true_class = rec.true_class or ""  # none in a recognize-mode bag (bags.recorded): the column stays blank
    truth = f"true class {true_class}" if true_class else "no true class"
    printer(f"\nreplay of episode {rec.start.episode} (seed {rec.start.seed}, {rec.start.mode}): {truth}, "
            f"{len(rec.steps)} recorded views")
    if rec.skipped:  # recorded but no part of any step (a flood of refused messages, strays): not replayed
        printer("skipped (no part of any step): " + ", ".join(f"{n} {what}" for what, n in sorted(rec.skipped.items())))
    printer(f"{TABLE_HEADER}  match")
    steps: list[ReplayedStep] = []
    verdict: cv.Verdict | None = None
    for i, step in enumerate(rec.steps):
        pace.wait_for(step.bag_ns)
        move = cv.msg_to_move(step.move_msg, space.dims) if step.move_msg is not None else None
        if i > 0:
            source.inbox.open(step.stamp)
        if step.move is not None:
            source.pub_move.publish(step.move)
        source.pub_image.publish(step.image)
        box = source.wait(step.stamp, [topics.BELIEF.name, topics.TERMINATION.name, topics.POSE_ESTIMATE.name],
                          pace.step_timeout)
        verdict = cv.Verdict.from_msg(cast(String, box[topics.TERMINATION.name]))
        probs = _probabilities(parts, cast(PointCloud2, box[topics.BELIEF.name]))
        rec_p, ok, why = _compare(parts, step, probs, verdict, pace.atol)
        est = cv.pose_msg_to_viewpoint(cast(PoseStamped, box[topics.POSE_ESTIMATE.name]), space.dims)
        true = cv.pose_msg_to_viewpoint(step.camera_pose, space.dims) if step.camera_pose is not None else None
        err = float(np.linalg.norm(space.difference(est, true))) if true is not None else None
        steps.append(ReplayedStep(i + 1, step.stamp, move, probs, rec_p, verdict, step.verdict, est, true, err, ok,
                                  why))
        row = format_row(i + 1, move, verdict.class_name, verdict.certainty, true_class, err)
        printer(f"{row}  {'yes' if ok else 'NO: ' + why}")
    assert verdict is not None
    d = rec.decision
    if d is None:
        decision_ok = False
        text = "no recorded decision"
    else:
        decision_ok = (d.class_name == verdict.class_name and d.views == len(steps) and d.reason == verdict.reason
                       and abs(d.certainty - verdict.certainty) <= pace.atol)
        text = (f"recorded {d.class_name} (certainty {d.certainty:.3f}, {_why(d.reason)}) after "
                f"{views_text(d.views)}")
    printer(f"decision: {verdict.class_name} (certainty {verdict.certainty:.3f}, "
            f"{_why(verdict.reason)}) after {views_text(len(steps))} -- {text}: "
            f"{'match' if decision_ok else 'MISMATCH'}")
    return ReplayedEpisode(rec.start.episode, rec.start.seed, rec.true_class, steps, verdict, d, decision_ok)


# --------------------------------------------------------------------------------------------- command line
#: at most this many differing settings are named in the refusal of a scenario the bag was not recorded with
MAX_NAMED_DIFFERENCES = 4
#: the settings named first: what decides the shape of the recorded messages
LEADING_SETTINGS = ("object_set", "dims")


def _why(reason: str | None) -> str:
    """A stop reason in words (``certainty`` -> 'the certainty threshold was reached')."""
    return STOP_REASONS.get(reason or "", reason or "not done")


def scenario_mismatch(bag: Path, recorded: str, given: str) -> str | None:
    """The refusal (two lines: the settings that differ, the command to use) when the scenario ``given`` differs in
    its settings from the one the bag ``recorded`` (its custom data); None when they agree, or when either cannot
    be loaded here (a file gone since, a misspelt name: the model's loading then says so)."""
    if recorded == given:
        return None
    try:
        ours, theirs = Scenario.load(recorded).to_params(), Scenario.load(given).to_params()
    except (OSError, ValueError):
        return None
    keys = sorted(set(ours) | set(theirs), key=lambda k: (k not in LEADING_SETTINGS, k))
    differ = [k for k in keys if ours.get(k) != theirs.get(k)]
    if not differ:
        return None
    named = "; ".join(f"{k}: {ours.get(k)!r} / {theirs.get(k)!r}" for k in differ[:MAX_NAMED_DIFFERENCES])
    more = f"; and {len(differ) - MAX_NAMED_DIFFERENCES} more" if len(differ) > MAX_NAMED_DIFFERENCES else ""
    return (f"replay: {bag} was recorded with scenario {recorded}, not {given} (recorded / given: {named}{more})\n"
            f"replay: use `replay {shlex.quote(str(bag))}` (its recorded scenario) or "
            f"`replay {shlex.quote(str(bag))} --scenario {shlex.quote(recorded)}`")


def _parse(argv: Sequence[str]) -> argparse.Namespace:
    p = CommandParser(prog="replay", description=(__doc__ or "").splitlines()[0])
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

    ns = _parse(list(sys.argv[1:] if argv is None else argv))
    ensure_local_discovery()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        info = open_bag(ns.bag)
        scenario = ns.scenario or info.custom_data.get("scenario") or "cups"
        recorded = info.custom_data.get("scenario")  # the settings first: a wrong scenario, then the messages
        refusal = None if ns.scenario is None or recorded is None else scenario_mismatch(ns.bag, recorded, ns.scenario)
        if refusal is not None:
            print(refusal, file=sys.stderr)
            return 2
        load_recording(ns.bag, ns.namespace)  # fail on a bad bag before loading the model
    except BagError as err:
        print(f"replay: {err}", file=sys.stderr)
        return 2
    print(f"replay: bag {ns.bag} ({info.message_count} messages), scenario '{scenario}', "
          f"{'as fast as possible' if ns.rate is None else f'rate x{ns.rate:g}'}", flush=True)
    # the scenario keys the run was given as parameters (planner -p t_max:=1), on its recorded scenario
    try:
        recorded_keys = info.custom_data.get("scenario_overrides") or "{}"
        given = json.loads(recorded_keys) if scenario == recorded else {}
        parts = components.load(scenario, overrides=given)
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
