"""``planner``: the coordinator of the active recognition loop, and the one command a user runs.

Lock-step, per capture stamp: ``avr/episode`` + ``avr/sim/reset`` (first capture) or ``avr/move``
-> ``avr/image`` -> ``avr/features`` -> ``avr/belief`` -> ``avr/termination`` -> (not done)
``avr/next_move`` -> the next ``avr/move``. Each answer must arrive within ``step_timeout`` seconds,
otherwise the episode stops with an error naming the topic that stayed silent; a message on
``avr/errors`` (or an error on ``avr/sim/status``) for the step stops it at once.

Modes: ``recognize`` (the viewpoint_policy node's policy: rl, random or info_gain) and ``train``
(random moves; the collected episodes become the experience base, written through the pipeline).

By default ``main()`` brings up the whole graph in this process (simulator, feature_extractor,
belief_fusion, viewpoint_policy, termination and the planner, each its own Node on one
MultiThreadedExecutor); ``--coordinator-only`` runs just the planner against nodes in other processes
(same ROS_DOMAIN_ID). It prints a per-step table, the decision and the number of views, and writes a
PNG per episode (belief over azimuth per class at each step, certainty curve).
"""
from __future__ import annotations

import argparse
import logging
import os
import sys
import threading
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node

from avr_interfaces import conversions as cv
from avr_interfaces import frames, topics

from . import components
from .common import LOG_THROTTLE_S, Param, ParameterError, declare, describe, ensure_local_discovery, scenario_param

log = logging.getLogger(__name__)

MODES = ("recognize", "train")
POLICIES = ("rl", "random", "info_gain")
#: the order in which a step's answers arrive; the first one missing is the one to blame
STEP_CHAIN = (topics.IMAGE, topics.FEATURES, topics.BELIEF, topics.TERMINATION)
PRODUCER = {topics.IMAGE.name: "simulator", topics.FEATURES.name: "feature_extractor",
            topics.BELIEF.name: "belief_fusion", topics.TERMINATION.name: "termination",
            topics.NEXT_MOVE.name: "viewpoint_policy", topics.POSE_ESTIMATE.name: "termination",
            topics.CAMERA_POSE.name: "simulator"}


def _scenario_verdict(v: cv.Verdict, class_names: Sequence[str]) -> cv.Verdict:
    """``v`` when its class is the scenario's class ``class_index``; else ValueError (a verdict of another graph)."""
    names = tuple(class_names)
    if not (0 <= v.class_index < len(names) and names[v.class_index] == v.class_name):
        raise ValueError(f"verdict class {v.class_name!r} (index {v.class_index}) is not one of the scenario's "
                         f"classes {list(names)}")
    return v


class StepError(RuntimeError):
    """A step failed: a topic stayed silent past the timeout, or a node reported an error."""


@dataclass
class StepRecord:
    t: int  # views fused so far
    move: np.ndarray | None  # the commanded move before this view (degrees); None for the first view
    top_class: str
    certainty: float
    probabilities: np.ndarray
    belief: Any  # core Belief
    pose_estimate: np.ndarray | None
    true_pose: np.ndarray | None
    pose_error: float | None
    stamp: int
    reward: float | None = None  # train mode: r of the move that led to this view


@dataclass
class EpisodeResult:
    episode: int
    seed: int
    mode: str
    true_class: str
    start_pose: np.ndarray
    steps: list[StepRecord] = field(default_factory=list)
    decision: cv.Decision | None = None

    @property
    def moves(self) -> list[np.ndarray]:
        return [s.move for s in self.steps if s.move is not None]

    @property
    def correct(self) -> bool:
        return self.decision is not None and self.decision.class_name == self.true_class


class PlannerNode(Node):
    """The coordinator. ``run_episode`` blocks; spin the node on an executor in another thread."""

    def __init__(self, parts: components.Components | None = None, **node_kwargs: Any) -> None:
        super().__init__("planner", **node_kwargs)
        self.params = declare(self, [
            scenario_param(),
            Param("mode", "recognize", "recognize (use the policy) or train (random moves, write the experience "
                  "base)", choices=MODES),
            Param("episodes", 1, "number of episodes to run", lo=1, hi=100000),
            Param("seed", 0, "seed of the first episode (episode i uses seed + i)", lo=0, hi=2**31 - 1),
            Param("step_timeout", 30.0, "seconds to wait for each answer of a step", lo=0.1, hi=3600.0),
            Param("startup_timeout", 30.0, "seconds to wait for the other nodes to appear", lo=0.1, hi=3600.0),
        ])
        self.parts = parts if parts is not None else components.load(self.params["scenario"])
        self._cond = threading.Condition()
        self._inbox: dict[int, dict[str, Any]] = {}
        self._errors: dict[int, str] = {}
        self._current: int | None = None
        self._last_stamp = 0
        self.pub_episode = topics.create_publisher(self, topics.EPISODE)
        self.pub_reset = topics.create_publisher(self, topics.SIM_RESET)
        self.pub_move = topics.create_publisher(self, topics.MOVE)
        self.pub_decision = topics.create_publisher(self, topics.DECISION)
        self.dropped: Counter[str] = Counter()  # input messages dropped, per kind
        dims, names = self.parts.space.dims, self.parts.class_names
        decoders: dict[topics.Topic, Any] = {
            topics.IMAGE: None, topics.FEATURES: None,  # only to name a silent topic: not decoded
            topics.BELIEF: lambda m: self.parts.belief_from(cv.cloud_to_belief(m, names)),
            topics.TERMINATION: lambda m: _scenario_verdict(cv.Verdict.from_msg(m), names),
            topics.POSE_ESTIMATE: lambda m: cv.pose_msg_to_viewpoint(m, dims),
            topics.CAMERA_POSE: lambda m: cv.pose_msg_to_viewpoint(m, dims),
            topics.NEXT_MOVE: lambda m: cv.msg_to_move(m, dims),
        }
        self.subs = [topics.create_subscription(self, t, self._store(t.name, d)) for t, d in decoders.items()]
        self.subs.append(topics.create_subscription(self, topics.ERRORS, self._on_error))
        self.subs.append(topics.create_subscription(self, topics.SIM_STATUS, self._on_status))

    # -- inbox --------------------------------------------------------------------------------
    def _drop(self, kind: str, message: str, error: bool = False) -> None:
        self.dropped[kind] += 1
        log = self.get_logger().error if error else self.get_logger().warning
        log(f"{message} (dropped so far: {dict(self.dropped)})", throttle_duration_sec=LOG_THROTTLE_S)

    def _store(self, name: str, decode: Any) -> Any:
        """A callback keeping the first *valid* message of the current step on ``name``, decoded."""
        def callback(msg: Any) -> None:
            try:
                stamp = cv.stamp_of(msg)
            except cv.ConversionError as err:
                self._drop("refused", f"message on {name} without a usable stamp ignored: {err}", error=True)
                return
            with self._cond:
                box = self._inbox.get(stamp)
                if box is None:
                    self.dropped["stale"] += 1  # an answer of an earlier step (or another planner's): normal
                    return
                if name in box:
                    self._drop("duplicate", f"duplicate message on {name} for stamp {stamp} ignored")
                    return
            try:
                value = msg if decode is None else decode(msg)
            except Exception as err:  # ConversionError, the core's validation errors, anything unforeseen
                self._drop("refused", f"invalid message on {name} for stamp {stamp} ignored: {describe(err)}",
                           error=True)
                return
            with self._cond:
                box = self._inbox.get(stamp)
                if box is not None and name not in box:
                    box[name] = value
                    self._cond.notify_all()
        return callback

    def _on_error(self, msg: Any) -> None:
        try:
            err = cv.NodeError.from_msg(msg)
        except cv.ConversionError as bad:
            self._drop("refused", f"unreadable message on {topics.ERRORS.name} ignored: {bad}", error=True)
            return
        stamp = cv.stamp_to_ns(err.header)
        with self._cond:
            key = stamp if stamp in self._inbox else (self._current if stamp == 0 else None)
            if key is not None:
                self._errors[key] = f"{err.node}: {err.message}"
                self._cond.notify_all()

    def _on_status(self, msg: Any) -> None:
        try:
            status = cv.Status.from_msg(msg)
        except cv.ConversionError as bad:
            self._drop("refused", f"unreadable message on {topics.SIM_STATUS.name} ignored: {bad}", error=True)
            return
        if status.level != "error":
            self.get_logger().info(f"simulator: {status.message}")
            return
        stamp = cv.stamp_to_ns(status.header)
        with self._cond:
            key = stamp if stamp in self._inbox else (self._current if stamp == 0 else None)
            if key is not None:
                self._errors[key] = f"simulator: {status.message}"
                self._cond.notify_all()

    def _new_stamp(self) -> int:
        now = self.get_clock().now().nanoseconds
        self._last_stamp = max(now, self._last_stamp + 1)
        with self._cond:
            self._inbox = {self._last_stamp: {}}
            self._current = self._last_stamp
        return self._last_stamp

    def _wait(self, stamp: int, wanted: topics.Topic, chain: Sequence[topics.Topic], t: int) -> Any:
        deadline = time.monotonic() + self.params["step_timeout"]
        with self._cond:
            while True:
                box = self._inbox[stamp]
                if stamp in self._errors:
                    raise StepError(f"view {t} (stamp {stamp}): {self._errors[stamp]}")
                if wanted.name in box:
                    return box[wanted.name]
                left = deadline - time.monotonic()
                if left <= 0:
                    missing = next((c for c in chain if c.name not in box), wanted)
                    got = ", ".join(sorted(box)) or "nothing"
                    raise StepError(
                        f"view {t} (stamp {stamp}): no message on '{missing.name}' ({missing.type_name}) within "
                        f"{self.params['step_timeout']:g} s (received for this step: {got}): is the "
                        f"{PRODUCER.get(missing.name, 'publishing')} node running on ROS_DOMAIN_ID="
                        f"{os.environ.get('ROS_DOMAIN_ID', '0')}? (parameter step_timeout sets the limit)")
                self._cond.wait(min(left, 0.5))

    # -- start-up -----------------------------------------------------------------------------
    def wait_for_graph(self, timeout: float | None = None) -> None:
        """Wait until every node of the graph is matched; raise StepError naming the missing ones."""
        timeout = self.params["startup_timeout"] if timeout is None else timeout
        need = [(self.pub_reset, topics.SIM_RESET, 1, "simulator"),
                (self.pub_move, topics.MOVE, 2, "simulator and belief_fusion"),
                (self.pub_episode, topics.EPISODE, 3, "belief_fusion, viewpoint_policy and termination")]
        subs = {topics.IMAGE.name: "simulator", topics.FEATURES.name: "feature_extractor",
                topics.BELIEF.name: "belief_fusion", topics.TERMINATION.name: "termination",
                topics.NEXT_MOVE.name: "viewpoint_policy", topics.POSE_ESTIMATE.name: "termination",
            topics.CAMERA_POSE.name: "simulator"}
        deadline = time.monotonic() + timeout
        while True:
            missing = [f"'{t.name}' has {p.get_subscription_count()} of {n} subscribers ({who})"
                       for p, t, n, who in need if p.get_subscription_count() < n]
            missing += [f"nobody publishes '{name}' ({who})" for name, who in subs.items()
                        if self.count_publishers(name) < 1]
            if not missing:
                return
            if time.monotonic() > deadline:
                raise StepError("the graph is incomplete after {:g} s: {}. Start the missing nodes on the same "
                                "ROS_DOMAIN_ID (now {}).".format(timeout, "; ".join(missing),
                                                                 os.environ.get("ROS_DOMAIN_ID", "0")))
            time.sleep(0.05)

    # -- episodes -----------------------------------------------------------------------------
    def run_episode(self, episode: int, seed: int, mode: str = "recognize") -> EpisodeResult:
        """One episode, lock-step; raises StepError on a timeout or a node's error."""
        if mode not in MODES:
            raise ParameterError(f"planner: mode must be one of {MODES}, got {mode!r}")
        parts = self.parts
        cls, start = parts.episode_start(seed, episode)
        start = np.asarray(start, dtype=np.float64)
        result = EpisodeResult(episode, seed, mode, parts.class_names[cls], start)
        stamp = self._new_stamp()
        header = cv.make_header(stamp, frames.OBJECT)
        self.pub_episode.publish(cv.EpisodeStart(episode, seed, mode, header).to_msg())
        # the episode start must be in every node's queue before the first capture's messages
        if not self.pub_episode.wait_for_all_acked(Duration(seconds=self.params["step_timeout"])):
            raise StepError(f"episode {episode}: the episode start on '{topics.EPISODE.name}' was not acknowledged "
                            f"within {self.params['step_timeout']:g} s by belief_fusion, viewpoint_policy and "
                            f"termination")
        env_seed = int(parts.episode_rngs(seed).get("env_seed", seed))  # the simulator's noise stream
        self.pub_reset.publish(cv.ResetRequest(parts.class_names[cls], start, env_seed, header).to_msg())
        move: np.ndarray | None = None
        train = mode == "train"
        if train and parts.reward is None:
            raise StepError("train mode needs the scenario's reward function (components.reward)")
        while True:
            t = len(result.steps) + 1
            verdict: cv.Verdict = self._wait(stamp, topics.TERMINATION, STEP_CHAIN, t)
            step = self._record(stamp, t, move, verdict)
            if train and move is not None:
                step.reward = float(parts.reward(step.belief, verdict.reason == "certainty", move))
            result.steps.append(step)
            # training runs every episode to T_max (the paper's 5.1 / core.training), recognition stops when done
            if (verdict.done and not train) or t >= parts.termination.t_max:
                break
            move = self._wait(stamp, topics.NEXT_MOVE, (topics.NEXT_MOVE,), t)
            stamp = self._new_stamp()
            self.pub_move.publish(cv.move_to_msg(move, cv.make_header(stamp, frames.OBJECT)))
        last = result.steps[-1]
        result.decision = cv.Decision(episode, last.top_class, parts.class_names.index(last.top_class),
                                      last.certainty, len(result.steps), verdict.reason, last.pose_estimate,
                                      result.true_class, last.pose_error, cv.make_header(stamp, frames.OBJECT))
        self.pub_decision.publish(result.decision.to_msg())
        return result

    def _record(self, stamp: int, t: int, move: np.ndarray | None, verdict: cv.Verdict) -> StepRecord:
        space = self.parts.space
        # different publishers, no order between them: wait for the rest of the step's messages too
        self._wait(stamp, topics.BELIEF, (topics.BELIEF,), t)
        self._wait(stamp, topics.POSE_ESTIMATE, (topics.POSE_ESTIMATE,), t)
        if self.count_publishers(topics.CAMERA_POSE.name) > 0:  # ground truth, when someone provides it
            self._wait(stamp, topics.CAMERA_POSE, (topics.CAMERA_POSE,), t)
        with self._cond:
            box = dict(self._inbox[stamp])
        belief = box[topics.BELIEF.name]
        est = box.get(topics.POSE_ESTIMATE.name)
        true = box.get(topics.CAMERA_POSE.name)
        err = None if est is None or true is None else float(np.linalg.norm(space.difference(est, true)))
        return StepRecord(t, move, verdict.class_name, verdict.certainty, belief.class_probabilities(), belief,
                          est, true, err, stamp)


# --------------------------------------------------------------------------------------------- output
def format_step(step: StepRecord, true_class: str) -> str:
    move = "start" if step.move is None else "[" + ", ".join(f"{m:+7.1f}" for m in step.move) + "]"
    err = "" if step.pose_error is None else f"{step.pose_error:6.1f}"
    return f"{step.t:>3}  {move:>18}  {step.top_class:>12}  {step.certainty:9.3f}  {true_class:>12}  {err:>9}"


TABLE_HEADER = f"{'t':>3}  {'move (deg)':>18}  {'top class':>12}  {'certainty':>9}  {'true class':>12}  {'pose err':>9}"


def plot_episode(result: EpisodeResult, path: Path, class_names: Sequence[str]) -> Path:
    """PNG: per step the belief over pose for every class (1-D: weighted histogram over azimuth; 2-D: particles
    over azimuth x elevation, dot area ~ weight; x: the true pose), and the certainty curve."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    n = len(result.steps)
    fig, axes = plt.subplots(n + 1, 1, figsize=(7, 1.6 * (n + 1) + 0.5), squeeze=False)
    bins = np.linspace(0.0, 360.0, 73)
    for ax, step in zip(axes[:n, 0], result.steps):
        b = step.belief
        wmax = float(b.weights.max()) or 1.0
        for k, name in enumerate(class_names):
            sel = b.classes == k
            lw = 1.2 if name == result.true_class else 0.8
            if b.space.dims == 1:
                hist, _ = np.histogram(b.poses[sel, 0], bins=bins, weights=b.weights[sel])
                ax.plot(0.5 * (bins[1:] + bins[:-1]), hist, label=name, lw=lw)
            else:  # azimuth x elevation: a dot per particle, its area in proportion to the weight
                ax.scatter(b.poses[sel, 0], b.poses[sel, 1], s=0.5 + 40.0 * b.weights[sel] / wmax, label=name,
                           alpha=0.6, linewidths=0)
        if step.true_pose is not None:
            if b.space.dims == 1:
                ax.axvline(step.true_pose[0], color="k", ls=":", lw=0.8)
            else:
                ax.plot(step.true_pose[0], step.true_pose[1], "kx", ms=6)
        if b.space.dims == 2:
            ax.set_ylim(*b.space.elevation_range)
        ax.set_xlim(0, 360)
        ax.set_ylabel(f"t={step.t}" + ("" if b.space.dims == 1 else "\nelev."))
    over = "azimuth" if result.steps[0].belief.space.dims == 1 else "azimuth x elevation"
    axes[0, 0].set_title(f"episode {result.episode}: belief over {over} per class (true: {result.true_class})")
    axes[0, 0].legend(fontsize=6, ncol=min(len(class_names), 6), loc="upper right")
    axes[n - 1, 0].set_xlabel("azimuth (deg)")
    ax = axes[n, 0]
    ax.plot([s.t for s in result.steps], [s.certainty for s in result.steps], "o-")
    ax.set_ylim(0, 1.05)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("views")
    ax.set_ylabel("certainty")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------------------------- bring-up
def make_graph_nodes(parts: components.Components, context: Any, policy: str | None = "rl",
                     with_simulator: bool = True, simulator_factory: Any = None,
                     scenario: str | None = None) -> list[Node]:
    """Every node of the graph except the planner, on ``context`` (the simulator first).

    ``policy`` None leaves the viewpoint_policy node's parameter to the parameter file (default rl);
    ``scenario`` sets every node's ``scenario`` parameter (they share ``parts``).
    """
    from rclpy.parameter import Parameter

    from .belief_fusion import BeliefFusionNode
    from .feature_extractor import FeatureExtractorNode
    from .termination import TerminationNode
    from .viewpoint_policy import ViewpointPolicyNode

    common = [] if scenario is None else [Parameter("scenario", value=scenario)]
    nodes: list[Node] = []
    try:
        if with_simulator:
            if simulator_factory is None:
                from avr_sim.sim_node import SimulatorNode  # type: ignore[attr-defined]

                # the scenario's settings win over a parameter file's (whose keys are the scenario's, not the node's)
                sim_params = [Parameter(k, value=v) for k, v in parts.simulator_settings.items()]
                nodes.append(SimulatorNode(context=context, parameter_overrides=sim_params))
            else:
                nodes.append(simulator_factory(context=context))
        nodes.append(FeatureExtractorNode(parts, context=context, parameter_overrides=list(common)))
        nodes.append(BeliefFusionNode(parts, context=context, parameter_overrides=list(common)))
        chosen = [] if policy is None else [Parameter("policy", value=policy)]
        nodes.append(ViewpointPolicyNode(parts, context=context, parameter_overrides=common + chosen))
        nodes.append(TerminationNode(parts, context=context, parameter_overrides=list(common)))
    except BaseException:
        for n in nodes:
            n.destroy_node()
        raise
    return nodes


def run(planner: PlannerNode, episodes: int, seed: int, mode: str, out: Path | None,
        printer: Any = print) -> list[EpisodeResult]:
    """Run ``episodes`` episodes, print the per-step table and decision, write PNGs into ``out``."""
    results = []
    planner.wait_for_graph()
    for i in range(episodes):
        res = planner.run_episode(i, seed + i, mode)
        printer(f"\nepisode {i} (seed {seed + i}, {mode}): true class {res.true_class}, start pose "
                f"{np.round(res.start_pose, 1).tolist()} deg")
        printer(TABLE_HEADER)
        for s in res.steps:
            printer(format_step(s, res.true_class))
        d = res.decision
        assert d is not None
        printer(f"decision: {d.class_name} (certainty {d.certainty:.3f}, {d.reason}) after {d.views} views"
                f" -- {'correct' if res.correct else 'WRONG, true ' + res.true_class}")
        if out is not None:
            png = plot_episode(res, out / f"episode_{i:03d}.png", planner.parts.class_names)
            printer(f"plot: {png}")
        results.append(res)
    if episodes > 1:
        rate = np.mean([r.correct for r in results])
        views = np.mean([len(r.steps) for r in results])
        printer(f"\nsummary: {episodes} episodes, recognition rate {rate:.3f}, mean views {views:.2f}")
    if mode == "train":
        printer(f"experience base written: {save_training(planner.parts, results)}")
    return results


def experience_from_results(results: Sequence[EpisodeResult], gamma: float, config: dict[str, Any]) -> Any:
    """The experience base of train-mode episodes: (s_t, a_t, R_t) with R_t of Eq. 19 (core.training)."""
    from avr_nodes.core.training import experience_from_sequences

    try:
        return experience_from_sequences(
            ((res.episode, [s.belief for s in res.steps[:-1]], [s.move for s in res.steps[1:]],
              [np.nan if s.reward is None else s.reward for s in res.steps[1:]]) for res in results), gamma, config)
    except ValueError as exc:
        raise StepError(f"cannot build the experience base from the training episodes: {exc}") from exc


def effective_policy(nodes: Sequence[Any], mode: str) -> str:
    """The policy the graph's viewpoint-policy node runs (``random`` in train mode), or ``external`` when it
    runs in another process (``--coordinator-only``)."""
    if mode == "train":
        return "random"
    from .viewpoint_policy import ViewpointPolicyNode

    for n in nodes:
        if isinstance(n, ViewpointPolicyNode):
            return str(n.params["policy"])
    return "external"


def save_training(parts: components.Components, results: list[EpisodeResult]) -> Any:
    """Turn train-mode episodes into the experience base and write it where recognize runs load it."""
    if parts.save_experience is None:
        raise StepError("this scenario's components cannot store an experience base")
    return parts.save_experience(experience_from_results(results, parts.gamma, parts.experience_config))


def _parse(argv: Sequence[str]) -> tuple[argparse.Namespace, list[str]]:
    p = argparse.ArgumentParser(
        prog="planner", description=__doc__.splitlines()[0],
        epilog="Arguments after --ros-args go to rclpy (e.g. --ros-args -p step_timeout:=60.0). Options left out "
               "come from --params-file (its /** section applies to every node), else the defaults.")
    p.add_argument("--scenario", help="scenario name (cups, figures, clutter) or parameter-file path; default: "
                   "the --params-file, else cups")
    p.add_argument("--policy", choices=POLICIES, help="viewpoint policy in recognize mode (default rl)")
    p.add_argument("--mode", choices=MODES, help="recognize (default) or train")
    p.add_argument("--episodes", type=int, help="number of episodes (default 1)")
    p.add_argument("--seed", type=int, help="seed of the first episode (default 0)")
    p.add_argument("--params-file", type=Path, help="ROS 2 parameter file for every node (a scenario file is one)")
    p.add_argument("--out", type=Path, default=Path("out") / "planner", help="directory for the PNG plots "
                   "(default out/planner)")
    p.add_argument("--no-plots", action="store_true", help="do not write PNGs")
    p.add_argument("--step-timeout", type=float, help="seconds to wait for each answer (parameter step_timeout)")
    p.add_argument("--cache-dir", help="cache of models and experience bases (default $AVR_CACHE_DIR, else "
                   "$XDG_CACHE_HOME/avr, else ~/.cache/avr)")
    p.add_argument("--experience-file", help="experience base to load (recognize) or write (train) instead of the "
                   "cached one")
    p.add_argument("--coordinator-only", action="store_true",
                   help="run only the planner; the other nodes run in other processes (same ROS_DOMAIN_ID)")
    from .recorder import add_recording_arguments

    add_recording_arguments(p)  # --runs-dir, --no-record: every run is recorded into a bag (docs/bags.md)
    ns, rest = p.parse_known_args(argv)
    if ns.episodes is not None and ns.episodes < 1:
        p.error(f"--episodes must be >= 1, got {ns.episodes}")
    if ns.seed is not None and ns.seed < 0:
        p.error(f"--seed must be >= 0, got {ns.seed}")
    if ns.params_file is not None and not ns.params_file.is_file():
        p.error(f"--params-file {ns.params_file} does not exist")
    if ns.scenario is None:
        ns.scenario = str(ns.params_file) if ns.params_file is not None else "cups"
    unknown = [a for a in rest if a.startswith("--") and a != "--ros-args"]
    if unknown and "--ros-args" not in rest[: rest.index(unknown[0])]:
        p.error(f"unrecognized arguments: {' '.join(unknown)}")
    return ns, rest


def main(argv: Sequence[str] | None = None) -> int:
    import rclpy
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.parameter import Parameter

    argv = list(sys.argv[1:] if argv is None else argv)
    ns, rest = _parse(argv)
    ensure_local_discovery()
    if ns.cache_dir is not None:  # the simulator node (assets) reads the cache directory from the environment
        os.environ["AVR_CACHE_DIR"] = str(ns.cache_dir)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    ros_args = list(rest)
    if ns.params_file is not None:
        ros_args = [*ros_args, "--ros-args", "--params-file", str(ns.params_file)]
    print(f"planner: scenario {ns.scenario}; loading the object model (built on first use, then cached; a "
          f"recognize run with policy rl also trains the experience base on first use)", flush=True)
    try:
        parts = components.load(ns.scenario, ns.cache_dir, ns.experience_file)
    except Exception as err:  # an unknown scenario, a model file it refuses or cannot read, ...
        log.debug("loading scenario %s failed", ns.scenario, exc_info=True)
        print(f"planner: cannot load scenario {ns.scenario}: {describe(err)}", file=sys.stderr)
        return 2
    from .recorder import install_signal_handlers, run_recorder

    install_signal_handlers()  # SIGTERM -> SystemExit: the finally below still closes the bag
    rclpy.init(args=["planner", *ros_args])
    ctx = rclpy.get_default_context()
    nodes: list[Node] = []
    executor = MultiThreadedExecutor(context=ctx)
    recorder = None
    spinner: threading.Thread | None = None
    try:
        # the recorder first, so that it hears everything the graph publishes
        recorder = run_recorder(ctx, ns.scenario, ns.runs_dir, enabled=not ns.no_record)
        executor.add_node(recorder)
        overrides = [Parameter("scenario", value=ns.scenario)]
        for name in ("mode", "episodes", "seed"):
            if getattr(ns, name) is not None:
                overrides.append(Parameter(name, value=getattr(ns, name)))
        if ns.step_timeout is not None:
            overrides.append(Parameter("step_timeout", value=float(ns.step_timeout)))
        planner = PlannerNode(parts, context=ctx, parameter_overrides=overrides)
        if not ns.coordinator_only:
            # train episodes move at random: no experience base needed (nor trained) to start the policy node
            policy = "random" if planner.params["mode"] == "train" else ns.policy
            nodes.extend(make_graph_nodes(parts, ctx, policy, scenario=ns.scenario))
        # the effective settings (the options, else the parameter files' or defaults), for whoever replays the bag
        recorder.set_custom_data("mode", str(planner.params["mode"]))
        recorder.set_custom_data("policy", effective_policy(nodes, planner.params["mode"]))
        nodes.append(planner)
        for n in nodes:
            executor.add_node(n)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        p = planner.params
        planner.wait_for_graph()
        if ns.coordinator_only and not recorder.wait_for_publishers():
            print("planner: the recorder is not matched with every publisher yet; the bag may miss early messages",
                  file=sys.stderr)
        print(f"planner: mode {p['mode']}, {p['episodes']} episode(s) from seed {p['seed']}"
              + ("" if ns.coordinator_only else f", policy {ns.policy or 'from the parameters (default rl)'}"),
              flush=True)
        run(planner, p["episodes"], p["seed"], p["mode"], None if ns.no_plots else ns.out)
        return 0
    except (StepError, ParameterError) as err:
        print(f"planner: {err}", file=sys.stderr)
        return 1
    except ValueError as err:  # e.g. policy rl without an experience base, a scenario the nodes refuse
        print(f"planner: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    finally:
        if recorder is not None:
            summary = recorder.close()
            if summary is not None and getattr(summary, "path", None) is not None:
                print(f"bag: {summary.path} ({summary.message_count} messages"
                      + (f", {summary.dropped} dropped" if summary.dropped else "")
                      + (f"; {summary.error}" if summary.error else "") + ")")
        executor.shutdown()
        if spinner is not None:
            # Join the spin thread before nodes and context go: a thread still inside rclpy at interpreter
            # exit aborts the process ("terminate called without an active exception") after a good run.
            spinner.join(timeout=10.0)
        for n in nodes:
            n.destroy_node()
        if recorder is not None:
            recorder.destroy_node()
        if rclpy.ok(context=ctx):
            rclpy.shutdown(context=ctx)


if __name__ == "__main__":
    sys.exit(main())
