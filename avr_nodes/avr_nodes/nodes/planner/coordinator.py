"""The coordinator: the planner node and its lock-step episode loop.

Per capture stamp: ``avr/episode`` + ``avr/sim/reset`` (first capture) or ``avr/move`` -> ``avr/image``
-> ``avr/features`` -> ``avr/belief`` -> ``avr/termination`` -> (not done) ``avr/next_move`` -> the next
``avr/move``. Each answer must arrive within ``step_timeout`` seconds, otherwise the episode stops with an
error naming the topic that stayed silent; a message on ``avr/errors`` (or an error on ``avr/sim/status``)
for the step stops it at once. The answers wait in a :class:`~avr_nodes.nodes.inbox.StepInbox`. A travel
report beyond what an arm moves in one step (``max_travel_rad``, ``max_move_s``) is refused, not summed; when
the executor that spins the planner stops (:meth:`PlannerNode.executor_stopped`), the open step and every later
one fail at once with that reason, and the run ends.
"""
from __future__ import annotations

import os
import time
from collections import Counter
from collections.abc import Callable, Sequence
from typing import Any, Protocol, cast

import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import String

from avr_interfaces import conversions as cv
from avr_interfaces import frames, topics
from avr_nodes.core.types import Belief

from .. import components
from ..common import (
    LOG_THROTTLE_S,
    MAX_REPORT,
    Param,
    ParameterError,
    clip,
    cloud_belief,
    declare,
    describe,
    scenario_param,
    scenario_setting,
)
from ..consistency import ROLES, GraphCheck
from ..inbox import Admission, StepFailed, StepInbox, StepTimedOut
from .diagnosis import flood_note, flood_timeout, forged_note, publishers_now, subscribers_now
from .handshake import second_planner_error, unmatched
from .records import GraphEpisode, GraphStep, captured_image

#: the planner's modes: 'recognize' (operation: the decision, no ground truth), 'evaluate' (simulator only: the
#: object is placed and the decision scored) and 'train'
MODES = ("evaluate", "recognize", "train")
#: the mode an episode start carries on the wire (cv.EpisodeStart.MODES): the recognition nodes do the same in
#: 'recognize' and 'evaluate'
WIRE_MODE = {"evaluate": "recognize", "recognize": "recognize", "train": "train"}
#: the order in which a step's answers arrive; the first one missing is the one to blame
STEP_CHAIN = (topics.IMAGE, topics.FEATURES, topics.BELIEF, topics.TERMINATION)
#: a step's messages that only some captures have (the simulator's ground truth and arm travel; a driver's travel):
#: waited for when someone publishes them
OPTIONAL_STEP_TOPICS: tuple[topics.Topic[Any], ...] = (topics.CAMERA_POSE, topics.TRAVEL)
#: the node that publishes each answer the planner waits for (named when the answer stays out)
PRODUCER = {topics.IMAGE.name: "simulator", topics.FEATURES.name: "feature_extractor",
            topics.BELIEF.name: "belief_fusion", topics.TERMINATION.name: "termination",
            topics.NEXT_MOVE.name: "viewpoint_policy", topics.POSE_ESTIMATE.name: "termination",
            topics.CAMERA_POSE.name: "simulator"}

Decoder = Callable[[Any], object]  # a received ROS message -> the value the inbox keeps


def _scenario_verdict(v: cv.Verdict, class_names: Sequence[str]) -> cv.Verdict:
    """``v`` when its class is the scenario's class ``class_index``; else ValueError (a verdict of another graph)."""
    names = tuple(class_names)
    if not (0 <= v.class_index < len(names) and names[v.class_index] == v.class_name):
        raise ValueError(f"verdict class {v.class_name!r} (index {v.class_index}) is not one of the scenario's "
                         f"classes {list(names)}")
    return v


class StepError(RuntimeError):
    """A step failed: a topic stayed silent past the timeout, or a node reported an error."""


class GraphStopped(StepError):
    """Nothing spins the planner's graph any more (its executor stopped): no later step can be answered."""


class EpisodeObserver(Protocol):
    """Told of an episode while it runs (the planner prints each step as it happens)."""

    def started(self, episode: GraphEpisode) -> None: ...  # before the episode start is published

    def stepped(self, episode: GraphEpisode, step: GraphStep) -> None: ...  # each view, once recorded


#: the planner's parameters (one named as a scenario key has the scenario's default and range)
PARAMETERS: tuple[Param, ...] = (
    scenario_param(),
    Param("mode", "recognize", "recognize (use the policy; no ground truth), evaluate (simulator only: "
          "score the decision) or train (random moves, write the experience base)", choices=MODES),
    Param("episodes", 1, "number of episodes to run", lo=1, hi=100000),
    scenario_setting("seed", "seed of the first episode (episode i uses seed + i)"),
    Param("step_timeout", 30.0, "seconds to wait for each answer of a step", lo=0.1, hi=3600.0),
    Param("startup_timeout", 30.0, "seconds to wait for the other nodes to appear", lo=0.1, hi=3600.0),
    Param("max_travel_rad", 64.0, "the most joint-space travel (rad, summed over the joints) one move may "
          "report on avr/travel; a larger report is refused, not summed (the default is above 8 joints x a full "
          "turn)",
          lo=0.0, hi=1e4),
    Param("silence_limit_s", 120.0, "a capture producer (simulator, robot or camera) that has published "
          "nothing on avr/image for longer than this (s) ends the run at its step's timeout, instead of "
          "failing every remaining episode one timeout at a time (0: never)", lo=0.0, hi=86400.0),
    Param("max_move_s", 3600.0, "the longest duration (s) one move may report on avr/travel; a longer "
          "report is refused", lo=0.0, hi=1e6),
)


class PlannerNode(Node):
    """The coordinator. ``run_episode`` blocks; spin the node on an executor in another thread."""

    #: node names of the planner's own helpers (its bag recorder): never taken for a peer
    own_helpers: tuple[str, ...] = ("avr_recorder",)

    def __init__(self, parts: components.Components | None = None, **node_kwargs: Any) -> None:
        super().__init__("planner", **node_kwargs)
        self.params = declare(self, list(PARAMETERS))
        self.parts = parts if parts is not None else components.load(self.params["scenario"])
        self.inbox = StepInbox()
        #: who publishes each awaited topic (named in a timeout); the robot layout sets its own (arm_layout)
        self.producers: dict[str, str] = dict(PRODUCER)
        # the optional topics someone publishes (ground truth, arm travel): run_episode looks them up once per episode
        self._optional: tuple[topics.Topic[Any], ...] = OPTIONAL_STEP_TOPICS
        self._last_stamp = 0
        #: the planner command's options (``planner.cli``), carried into the command a refusal names
        self.command_line: list[str] = []
        #: keep each view's camera image in its step (``GraphStep.image``, for the episode's plot)
        self.keep_images = True
        #: why nothing spins this node any more (set by :meth:`executor_stopped`); None while it is spun
        self.stopped: str | None = None
        #: when a capture (any message on avr/image) was last heard, or the first request asked for one (monotonic s)
        self._image_heard: float | None = None
        self.pub_episode = topics.create_publisher(self, topics.EPISODE)
        self.pub_reset = topics.create_publisher(self, topics.SIM_RESET)
        self.pub_move = topics.create_publisher(self, topics.MOVE)
        self.pub_decision = topics.create_publisher(self, topics.DECISION)
        self.request_publishers = {topics.SIM_RESET.name: self.pub_reset, topics.MOVE.name: self.pub_move,
                                   topics.EPISODE.name: self.pub_episode}
        self.dropped: Counter[str] = Counter()  # input messages dropped, per kind
        dims, names = self.parts.space.dims, self.parts.class_names
        decoders: dict[topics.Topic, Decoder | None] = {
            topics.IMAGE: None, topics.FEATURES: None,  # only to name a silent topic: not decoded
            topics.BELIEF: lambda m: cloud_belief(self.parts, m),
            topics.TERMINATION: lambda m: _scenario_verdict(cv.Verdict.from_msg(m), names),
            topics.POSE_ESTIMATE: lambda m: cv.pose_msg_to_viewpoint(m, dims),
            topics.CAMERA_POSE: lambda m: cv.pose_msg_to_viewpoint(m, dims),
            topics.NEXT_MOVE: lambda m: self.parts.space.check_move(cv.msg_to_move(m, dims)),
            topics.TRAVEL: self._travel,
            topics.SIM_PLACED: cv.Placement.from_msg,  # a placer's acknowledgement (evaluate in the robot layout)
        }
        # the stamp-only topics arrive serialized (raw): their stamp is read from the bytes, no message is built
        self.subs = [topics.create_subscription(self, t, self._store(t.name, d), raw=d is None)
                     for t, d in decoders.items()]
        self.subs.append(topics.create_subscription(self, topics.ERRORS, self._on_error))
        self.subs.append(topics.create_subscription(self, topics.SIM_STATUS, self._on_status))
        # what the other nodes run with (latched announcements), compared with what this planner's scenario gives
        self.graph_check = GraphCheck({role: self.parts.node_settings(role) for role in ROLES},
                                      self.parts.simulator_settings)
        self.graph_check.listen(self, lambda why: self._drop("refused", why, error=True))

    # -- inbox --------------------------------------------------------------------------------
    def _drop(self, kind: str, message: str, error: bool = False) -> None:
        self.dropped[kind] += 1
        text = f"{message} (dropped so far: {dict(self.dropped)})"
        if error:  # one call site per severity: rclpy refuses a throttled call site that changes it (ValueError)
            self.get_logger().error(text, throttle_duration_sec=LOG_THROTTLE_S)
        else:
            self.get_logger().warning(text, throttle_duration_sec=LOG_THROTTLE_S)

    def _store(self, name: str, decode: Decoder | None) -> Callable[[Any], None]:
        """A callback keeping the first *valid* message of the current step on ``name``, decoded (``decode`` None:
        a serialized message, of which only the stamp counts)."""
        def callback(msg: Any) -> None:
            if name == topics.IMAGE.name:
                self._image_heard = time.monotonic()  # alive, whatever the message is
            try:
                stamp = cv.serialized_stamp_ns(msg) if decode is None else cv.stamp_of(msg)
            except cv.ConversionError as err:
                self._drop("refused", f"message on {name} without a usable stamp ignored: {err}", error=True)
                return
            admission = self.inbox.admission(stamp, name)
            if admission is Admission.STALE:
                self.dropped["stale"] += 1  # an answer of an earlier step (or another planner's): normal
                self.inbox.note_foreign(name)  # ... unless a flood: named in a timeout of this step
                return
            if admission is Admission.DUPLICATE:
                self._drop("duplicate", f"duplicate message on {name} for stamp {stamp} ignored")
                return
            try:
                value = msg if decode is None else decode(msg)
            except Exception as err:  # ConversionError, the core's validation errors, anything unforeseen
                self._drop("refused", f"invalid message on {name} for stamp {stamp} ignored: {describe(err)}",
                           error=True)
                return
            self.inbox.put(stamp, name, value)
        return callback

    def _travel(self, msg: String) -> cv.TravelReport:
        """A travel report within the bounds of one move (``max_travel_rad``, ``max_move_s``); ValueError else."""
        travel = cv.TravelReport.from_msg(msg)  # finite and >= 0
        most, longest = self.params["max_travel_rad"], self.params["max_move_s"]
        if travel.joint_rad > most:
            raise ValueError(f"joint_rad {travel.joint_rad:.6g} rad is more than one move can travel (at most "
                             f"{most:g} rad, parameter max_travel_rad): not summed into the episode's travel")
        if travel.duration_s > longest:
            raise ValueError(f"duration_s {travel.duration_s:.6g} s is longer than one move may take (at most "
                             f"{longest:g} s, parameter max_move_s): not summed")
        return travel

    def executor_stopped(self, reason: str) -> None:
        """Nothing spins this node any more (``GraphSpinner``): the open step fails at once with ``reason``, and
        every later wait (and ``wait_for_graph``) raises :class:`GraphStopped`, so the run ends. A capture producer
        silent for longer than ``silence_limit_s`` ends the run the same way (``_refuse_silence``)."""
        self.stopped = f"{reason}; no node of this process answers any more"
        current = self.inbox.current
        if current is not None:
            self.inbox.fail(current, f"{self.stopped}, the run ends")

    def _refuse_stopped(self) -> None:
        if self.stopped is not None:
            raise GraphStopped(f"{self.stopped}; the run ends")

    def _on_error(self, msg: String) -> None:
        try:
            err = cv.NodeError.from_msg(msg)
        except cv.ConversionError as bad:
            self._drop("refused", f"unreadable message on {topics.ERRORS.name} ignored: {bad}", error=True)
            return
        stamp = cv.stamp_to_ns(err.header)
        reason = f"{clip(err.node)}: {clip(err.message, MAX_REPORT)}"
        if stamp != 0 and stamp == self.inbox.current:  # it ends the step: may it be forged?
            reason += forged_note(self, topics.ERRORS.name, self._graph_names())
        if not self.inbox.fail(stamp, reason) and stamp != 0:
            self.inbox.note_foreign(topics.ERRORS.name)

    def _graph_names(self) -> set[str]:
        """The node names of the graph: those that announced themselves (as of the last look), this
        planner and its helpers. Safe on an executor thread (no refresh of the announcements)."""
        announced = {i.node for i in self.graph_check.announcements.current()}
        return {*announced, self.get_name(), *self.own_helpers}

    def _on_status(self, msg: String) -> None:
        try:
            status = cv.Status.from_msg(msg)
        except cv.ConversionError as bad:
            self._drop("refused", f"unreadable message on {topics.SIM_STATUS.name} ignored: {bad}", error=True)
            return
        if status.level != "error":
            self.get_logger().info(f"simulator: {clip(status.message, MAX_REPORT)}")
            return
        if status.extra.get("stale") is True:  # someone else's old request, refused: no error of this step's
            self._drop("stale_request", f"simulator: {clip(status.message, MAX_REPORT)}")
            return
        self.inbox.fail(cv.stamp_to_ns(status.header), f"simulator: {status.message}")

    def _new_stamp(self) -> int:
        now = self.get_clock().now().nanoseconds
        self._last_stamp = max(now, self._last_stamp + 1)
        self.inbox.open(self._last_stamp)
        return self._last_stamp

    def _wait(self, stamp: int, wanted: topics.Topic, chain: Sequence[topics.Topic], t: int) -> object:
        timeout = self.params["step_timeout"]
        self._refuse_stopped()
        try:
            return self.inbox.wait(stamp, (wanted.name,), timeout)[wanted.name]
        except StepFailed as failed:
            if self.stopped is not None:
                raise GraphStopped(f"view {t} (stamp {stamp}): {failed.reason}") from None
            raise StepError(f"view {t} (stamp {stamp}): {failed.reason}{self._second_planner_note()}") from None
        except StepTimedOut as late:
            missing = next((c for c in chain if c.name not in late.received), wanted)
            got = ", ".join(sorted(late.received)) or "nothing"
            self._refuse_silence(missing, t, stamp)
            head = (f"view {t} (stamp {stamp}): no message on '{missing.name}' "
                    f"({missing.type_name}) within {timeout:g} s (received for this step: {got})")
            producer = self.producers.get(missing.name, "publishing")
            domain = os.environ.get("ROS_DOMAIN_ID", "0")
            note = flood_note(self, self.inbox.foreign(), self.producers)
            if note:  # the flood, not the producer
                text = flood_timeout(head, note, producer, domain)
                raise StepError(text + self._second_planner_note()) from None
            raise StepError(
                f"{head}: {publishers_now(self, missing.name)}: is the {producer} node running on "
                f"ROS_DOMAIN_ID={domain}? (parameter step_timeout sets the limit)"
                f"{self._second_planner_note()}") from None

    def _refuse_silence(self, missing: topics.Topic, t: int, stamp: int) -> None:
        """After a step's timeout on ``avr/image``: when nothing came on it for longer than ``silence_limit_s``, the
        capture producer is taken for dead (killed, stopped, unplugged): :class:`GraphStopped`, and the run ends."""
        limit = self.params["silence_limit_s"]
        if missing.name != topics.IMAGE.name or limit <= 0 or self._image_heard is None:
            return
        silent = time.monotonic() - self._image_heard
        if silent <= limit:
            return
        who = self.producers.get(topics.IMAGE.name, "simulator")
        behind = "" if who == "simulator" else " (or the robot or camera behind it)"
        self.stopped = (f"the {who}{behind} has published nothing on '{topics.IMAGE.name}' "
                        f"for {silent:.0f} s, more than silence_limit_s = {limit:g} s: is it running on "
                        f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}?")
        raise GraphStopped(f"view {t} (stamp {stamp}): {self.stopped}; the run ends") from None

    def _second_planner_note(self) -> str:
        """Why a step may really have failed: another planner on the domain (empty when there is none)."""
        error = second_planner_error(self, self.pub_episode)
        return "" if error is None else f". But: {error}"

    # -- start-up -----------------------------------------------------------------------------
    def wait_for_graph(self, timeout: float | None = None) -> None:
        """Wait until every node of the graph is matched and has announced what it runs with; raise StepError
        naming the missing ones, or at once naming the nodes whose settings differ from this
        planner's scenario (a node name announced with two settings, a conflict, is waited out
        until the timeout)."""
        timeout = self.params["startup_timeout"] if timeout is None else timeout
        deadline = time.monotonic() + timeout
        while True:
            self._refuse_stopped()
            self.refuse_second_planner()
            missing = unmatched(self, self.graph_check, self.request_publishers, self.own_helpers)
            missing += [f"nobody publishes '{name}' ({who})" for name, who in self.producers.items()
                        if self.count_publishers(name) < 1]
            if not missing:
                missing = [f"{role} has not announced its settings on '{topics.NODE_INFO.name}'"
                           for role in self.graph_check.silent(self.get_node_names())]
            names = self.get_node_names()
            conflicted = not missing and self.graph_check.announcements.conflicts(names)
            if not missing and not (conflicted and time.monotonic() <= deadline):
                # a conflict (another process announces under a node's name) is waited out: it is
                # forgotten once its sender leaves; a node's own other settings are refused at once
                self.refuse_mismatched_nodes()
                return
            if time.monotonic() > deadline:
                raise StepError("the graph is incomplete after {:g} s: {}. Start the missing nodes on the same "
                                "ROS_DOMAIN_ID (now {}).".format(timeout, "; ".join(missing),
                                                                 os.environ.get("ROS_DOMAIN_ID", "0")))
            time.sleep(0.05)

    def refuse_second_planner(self) -> None:
        """Raise StepError naming any other node that publishes this planner's ``avr/episode``."""
        error = second_planner_error(self, self.pub_episode)
        if error is not None:
            raise StepError(error)

    def refuse_mismatched_nodes(self) -> None:
        """Raise StepError naming every setting of a node (heard so far) that differs from this planner's scenario,
        one a line, and the one command that makes the graph alike (``GraphCheck.refusal``)."""
        text = self.graph_check.refusal(self.params["scenario"], self.get_node_names(), self.command_line,
                                        self.parts.simulator_ros_args(), label=self.parts.scenario)
        if text is not None:
            raise StepError(text)

    # -- episodes -----------------------------------------------------------------------------
    def run_episode(self, episode: int, seed: int, mode: str = "evaluate",
                    observer: EpisodeObserver | None = None) -> GraphEpisode:
        """One episode, lock-step; raises StepError on a timeout or a node's error (``observer`` has seen the
        steps before it). ``mode`` 'recognize' keeps no true class and no pose error (the command's default);
        this method's default, 'evaluate', scores against the class the seed places (simulator tests)."""
        if mode not in MODES:
            raise ParameterError(f"planner: mode must be one of {MODES}, got {mode!r}")
        self._refuse_stopped()
        parts = self.parts
        cls, start = parts.episode_start(seed, episode)
        start = np.asarray(start, dtype=np.float64)
        scored = mode != "recognize"
        if mode == "evaluate":
            self.check_placement()
        result = GraphEpisode(episode, seed, mode, parts.class_names[cls] if scored else None, start)
        if observer is not None:
            observer.started(result)
        self.refuse_mismatched_nodes()
        stamp = self._new_stamp()
        header = cv.make_header(stamp, frames.OBJECT)
        self.pub_episode.publish(cv.EpisodeStart(episode, seed, WIRE_MODE[mode], header, self.parts.scenario or
                                                 self.params["scenario"], self.graph_check.fingerprints).to_msg())
        # the episode start must be in every node's queue before the first capture's messages
        if not self.pub_episode.wait_for_all_acked(Duration(seconds=self.params["step_timeout"])):
            raise StepError(f"episode {episode}: the episode start on '{topics.EPISODE.name}' was not acknowledged "
                            f"by every subscriber within {self.params['step_timeout']:g} s; "
                            f"{subscribers_now(self, topics.EPISODE.name, self._graph_names())}")
        env_seed = int(parts.episode_rngs(seed).get("env_seed", seed))  # the simulator's noise stream
        # the seed's class: a simulator shows it (also in recognize mode: its world needs an object); a driver of a
        # real arm ignores it
        # how many avr/image readers this planner sees: the capture waits until they are matched (ResetRequest)
        readers = self.count_subscribers(topics.IMAGE.name)
        if self._image_heard is None:  # silence counts from the first capture asked for
            self._image_heard = time.monotonic()
        self.pub_reset.publish(cv.ResetRequest(parts.class_names[cls], start, env_seed, header, readers).to_msg())
        if mode == "evaluate" and self._placer_needed():
            self.confirm_placement(stamp, parts.class_names[cls])
        move: np.ndarray | None = None
        train = mode == "train"
        # ground truth, when someone provides it: one graph query per episode, not per view
        self._optional = tuple(o for o in OPTIONAL_STEP_TOPICS if self.count_publishers(o.name) > 0)
        if train and parts.reward is None:
            raise StepError("train mode needs the scenario's reward function (components.reward)")
        while True:
            t = len(result.steps) + 1
            verdict = cast(cv.Verdict, self._wait(stamp, topics.TERMINATION, STEP_CHAIN, t))
            if verdict.t != t:  # termination counted a capture this planner did not ask for (or missed one)
                raise StepError(f"view {t} (stamp {stamp}): termination's verdict counts {verdict.t} views, this "
                                f"planner asked for {t}; a disagreeing verdict decides nothing (did a belief this "
                                f"planner never asked for reach termination?)")
            step = self._record(stamp, t, move, verdict, scored)
            if train and move is not None:
                # the move's travel (avr/travel) enters the reward's travel price, as in the core's training
                assert parts.reward is not None and step.belief is not None  # checked above; _record sets it
                step.reward = float(parts.reward(step.belief, verdict.reason == "certainty", move,
                                                 travel_rad=step.travel_rad))
            result.add(step)  # fills the executed move from the reached camera poses
            if observer is not None:
                observer.stepped(result, step)
            # training runs every episode to T_max (the paper's 5.1 / core.training), recognition stops when done
            if (verdict.done and not train) or t >= parts.termination.t_max:
                break
            move = cast(np.ndarray, self._wait(stamp, topics.NEXT_MOVE, (topics.NEXT_MOVE,), t))
            stamp = self._new_stamp()
            self.pub_move.publish(cv.move_to_msg(move, cv.make_header(stamp, frames.OBJECT)))
        last = result.steps[-1]
        result.decision = cv.Decision(episode, last.top_class, parts.class_names.index(last.top_class),
                                      last.certainty, len(result.steps), verdict.reason, last.pose_estimate,
                                      result.true_class, last.pose_error, cv.make_header(stamp, frames.OBJECT))
        self.pub_decision.publish(result.decision.to_msg())
        return result

    def _placer_needed(self) -> bool:
        """Whether the object is placed by someone else than the capture producer (the robot layout: a placer
        behind the viewpoint_driver), whose acknowledgement an evaluation then needs."""
        return self.producers[topics.IMAGE.name] != "simulator"

    def check_placement(self) -> None:
        """Before an evaluation episode of the robot layout: StepError at once when no node but this planner's own
        helpers (its bag recorder) takes ``avr/sim/place`` (a real arm's graph has nobody there)."""
        if not self._placer_needed():
            return
        mine = {*self.own_helpers, self.get_name()}
        takers = [i.node_name for i in self.get_subscriptions_info_by_topic(topics.SIM_PLACE.name)
                  if i.node_name not in mine]
        if not takers:
            raise StepError(f"mode evaluate needs a simulator that places the object, but nobody subscribes "
                            f"'{topics.SIM_PLACE.name}' (a real arm cannot be scored: use --mode recognize, or start "
                            f"the simulation package's robot and the viewpoint_driver with place_objects:=true)")

    def confirm_placement(self, stamp: int, class_name: str) -> cv.Placement:
        """Wait (``step_timeout``) for the placer's acknowledgement on ``avr/sim/placed`` that it placed
        ``class_name`` for the reset of ``stamp``; StepError otherwise: an unplaced object is never scored."""
        timeout = self.params["step_timeout"]
        how = (f"a real arm cannot be scored: use --mode recognize, or start the simulation package's robot and the "
               f"viewpoint_driver with place_objects:=true, which acknowledges each placement of '{topics.SIM_PLACE.name}' on "
               f"'{topics.SIM_PLACED.name}'")
        try:
            box = self.inbox.wait(stamp, (topics.SIM_PLACED.name,), timeout)
            placed = cast(cv.Placement, box[topics.SIM_PLACED.name])
        except StepFailed as failed:
            raise StepError(f"view 1 (stamp {stamp}): {failed.reason}") from None
        except StepTimedOut:
            raise StepError(f"mode evaluate needs a simulator that places the object, but nobody acknowledged the "
                            f"placement of {class_name!r} for this episode (stamp {stamp}) on "
                            f"'{topics.SIM_PLACED.name}' within {timeout:g} s ({how})") from None
        if placed.object != class_name:
            raise StepError(f"mode evaluate: the placer acknowledged {placed.object!r} for this episode (stamp "
                            f"{stamp}), not its object {class_name!r}; the episode is not scored")
        return placed

    def _record(self, stamp: int, t: int, move: np.ndarray | None, verdict: cv.Verdict,
                scored: bool = True) -> GraphStep:
        space = self.parts.space
        # different publishers, no order between them: wait for the rest of the step's messages too
        self._wait(stamp, topics.BELIEF, (topics.BELIEF,), t)
        self._wait(stamp, topics.POSE_ESTIMATE, (topics.POSE_ESTIMATE,), t)
        for optional in self._optional:  # when someone provides it (looked up per episode)
            self._wait(stamp, optional, (optional,), t)
        box = self.inbox.received(stamp)
        belief = cast(Belief, box[topics.BELIEF.name])
        travel = cast("cv.TravelReport | None", box.get(topics.TRAVEL.name))
        est = cast("np.ndarray | None", box.get(topics.POSE_ESTIMATE.name))
        true = cast("np.ndarray | None", box.get(topics.CAMERA_POSE.name))
        err: float | None = None
        if scored and est is not None and true is not None:  # recognize: the camera pose is no ground truth
            err = float(np.linalg.norm(space.difference(est, true)))
        return GraphStep(t, move, verdict.class_name, verdict.certainty, belief.class_probabilities(), belief,
                         est, true, err, stamp, travel_rad=None if travel is None else travel.joint_rad,
                         duration_s=None if travel is None else travel.duration_s,
                         image=captured_image(box.get(topics.IMAGE.name)) if self.keep_images else None)
