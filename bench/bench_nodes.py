"""Benchmark of the node graph (issues 6 and 14); not a test.

The cups scenario (model and experience from the cache, built on first use) with the random policy, so the
policy's own cost does not dominate: the same episodes (same seeds) run

- through the whole graph in one process (avr_sim's simulator node and the five avr_nodes nodes on the
  graph's executor, ``GraphSpinner``: rclpy's EventsExecutor; messages through DDS on this machine),
- through ``core.episode.run_episode`` on a Simulator of the same settings, each core episode right before
  the graph's episode of the same seed (paired: a slow stretch of the machine hits both of a pair), and
- with the simulator and the four recognition nodes in a second process
  (``python -m avr_nodes.nodes.planner.bringup``, started and stopped by pid here) and the planner in this
  one (localhost discovery, this process's ROS_DOMAIN_ID).

Episode 0 is the cold start (first render, first messages, lazily built caches): reported apart
(``*_cold_*``); the steady-state figures are medians over episodes 1..N-1.

Figures: graph_step_ms (median wall time per view in the graph), core_step_ms (the same in the core
runner), graph_overhead_ms (the median over episodes of the difference graph - core per view, same seed:
conversions, DDS and the lock-step hand-offs; graph_overhead_of_medians_ms is the difference of the two
medians, the figure's definition before the pairing),
graph_episode_s (median episode wall time), graph_hop_<from>_<to>_ms (median time between the publish calls
of one capture: the planner's request (reset or move) -> the image -> the features -> the belief -> the
verdict and the next move -> the planner's next request, i.e. the planner having seen every answer),
graph_two_process_step_ms / graph_two_process_overhead_ms, graph_cold_episode_s / graph_cold_step_ms.

``--quick``: 2 episodes (the cold one and one steady-state episode) instead of 16, both layouts.

    .venv/bin/python bench/bench_nodes.py [--executors events single multi] [--episodes N] [--no-two-process]
                                          [--quick]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    p = str(ROOT / sub)
    if p not in sys.path:
        sys.path.insert(0, p)

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
from avr_interfaces.qos import use_transport_defaults  # noqa: E402

use_transport_defaults()  # the graph's Fast DDS profile, as every avr process uses it (the child inherits it)
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))

import numpy as np  # noqa: E402

EPISODES = 16  # seeds 0..15; episode 0 is the cold start
QUICK_EPISODES = 2  # the cold start and one steady-state episode
#: the publish calls of one capture, in protocol order ("request" = the planner's reset or move)
HOPS = (("request", "image"), ("image", "features"), ("features", "belief"), ("belief", "termination"),
        ("belief", "next_move"), ("answers", "next_request"))
#: what run() reports with its defaults (one executor, both layouts)
FIGURES = ("core_step_ms", "graph_step_ms", "graph_overhead_ms", "graph_overhead_of_medians_ms", "graph_episode_s",
           "graph_cold_episode_s", "graph_cold_step_ms", *(f"graph_hop_{a}_{b}_ms" for a, b in HOPS),
           "graph_two_process_step_ms", "graph_two_process_overhead_ms", "graph_two_process_cold_episode_s")
_TOPIC_KEY = {"avr/sim/reset": "request", "avr/move": "request", "avr/image": "image", "avr/features": "features",
              "avr/belief": "belief", "avr/termination": "termination", "avr/next_move": "next_move",
              "avr/pose_estimate": "pose_estimate", "avr/decision": "decision"}


def _core_simulator(st: dict):
    from avr_sim.simulator import Simulator, simulator_arguments

    return Simulator(**simulator_arguments(st))


class PublishClock:
    """Times every publish call of the given nodes, per (kind, capture stamp): the hops without a probe node
    (a probe's callbacks would queue on the same executor and shift what they measure)."""

    def __init__(self) -> None:
        self.at: dict[int, dict[str, float]] = defaultdict(dict)

    def watch(self, nodes: Sequence[Any]) -> None:
        for node in nodes:
            for pub in node.publishers:
                key = _TOPIC_KEY.get(pub.topic_name.lstrip("/"))
                if key is not None:
                    pub.publish = self._timed(pub.publish, key)

    def _timed(self, publish: Callable[[Any], None], key: str) -> Callable[[Any], None]:
        from avr_interfaces import conversions as cv

        def timed(msg: Any) -> None:
            t = time.perf_counter()
            try:
                stamp = cv.stamp_of(msg)
            except cv.ConversionError:
                stamp = None
            if stamp is not None:
                self.at[stamp].setdefault(key, t)
            publish(msg)
        return timed

    def hops(self) -> dict[str, list[float]]:
        """Per hop the list of its durations (ms) over every capture; the last hop ends at the next capture's
        request (or the decision)."""
        out: dict[str, list[float]] = defaultdict(list)
        stamps = sorted(self.at)
        for i, s in enumerate(stamps):
            d = dict(self.at[s])
            answers = [d[k] for k in ("termination", "next_move", "pose_estimate") if k in d]
            if answers:
                d["answers"] = max(answers)
            nxt = self.at[stamps[i + 1]].get("request") if i + 1 < len(stamps) else None
            if "decision" in d:
                nxt = d["decision"]
            if nxt is not None:
                d["next_request"] = nxt
            for a, b in HOPS:
                if a in d and b in d:
                    out[f"{a}_{b}"].append((d[b] - d[a]) * 1e3)
        return out


class CoreRunner:
    """``core.episode.run_episode`` on a Simulator of the graph's settings, one episode at a time."""

    def __init__(self, parts: Any) -> None:
        self.parts = parts
        self.env = _core_simulator(parts.simulator_settings)
        self.policy = parts.make_policy("random")

    def step_s(self, i: int) -> float:
        """Episode ``i`` (seed i): its wall time per view (s)."""
        from avr_nodes.core.episode import run_episode

        parts = self.parts
        cls, start = parts.episode_start(i, i)
        rngs = parts.episode_rngs(i)
        self.env.rng = np.random.default_rng(rngs["env_seed"])
        t0 = time.perf_counter()
        res = run_episode(self.env, parts.likelihood, parts.make_filter(rngs["fusion"]), self.policy,
                          parts.termination, cls, start, rngs["policy"])
        return (time.perf_counter() - t0) / res.n_views

    def close(self) -> None:
        self.env.close()


def _episodes(planner: Any, n: int, core: CoreRunner | None = None
              ) -> tuple[list[float], list[float], list[float]]:
    """Per episode (seeds 0..n-1): graph wall time (s), graph wall time per view (s) and, with ``core``, the
    core runner's wall time per view for the same seed, run right before the graph's (paired: a slow stretch
    of the machine hits both sides of a pair, not one side of the comparison)."""
    walls, steps, core_steps = [], [], []
    for i in range(n):
        if core is not None:
            core_steps.append(core.step_s(i))
        t0 = time.perf_counter()
        res = planner.run_episode(i, i)
        dt = time.perf_counter() - t0
        walls.append(dt)
        steps.append(dt / len(res.steps))
    return walls, steps, core_steps


def graph_in_process(parts: Any, n: int, executor: str = "events", clock: PublishClock | None = None,
                     core: CoreRunner | None = None) -> tuple[list[float], list[float], list[float]]:
    import rclpy

    from avr_nodes.nodes.planner import PlannerNode, make_graph_nodes
    from avr_nodes.nodes.planner.bringup import GraphSpinner

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    nodes = make_graph_nodes(parts, ctx, "random")
    planner = PlannerNode(parts, context=ctx)
    if clock is not None:
        clock.watch([*nodes, planner])
    try:
        with GraphSpinner(ctx, [*nodes, planner], executor):
            planner.wait_for_graph()
            return _episodes(planner, n, core)
    finally:
        for node in (*nodes, planner):
            node.destroy_node()
        rclpy.shutdown(context=ctx)


def graph_two_process(parts: Any, n: int) -> tuple[list[float], list[float]]:
    """The planner here, every other node in one child process (started and stopped by its pid)."""
    import rclpy

    from avr_nodes.nodes.planner import PlannerNode
    from avr_nodes.nodes.planner.bringup import GraphSpinner

    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT / s) for s in ("avr_interfaces", "avr_nodes", "sim")] + [os.environ.get("PYTHONPATH", "")]))
    child = subprocess.Popen([sys.executable, "-m", "avr_nodes.nodes.planner.bringup", "--scenario", "cups",
                              "--policy", "random"], env=env, stdout=subprocess.DEVNULL)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    planner = PlannerNode(parts, context=ctx)
    try:
        with GraphSpinner(ctx, [planner]):
            planner.wait_for_graph(timeout=120.0)
            walls, steps, _ = _episodes(planner, n)
            return walls, steps
    finally:
        child.terminate()
        try:
            child.wait(timeout=20)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
        planner.destroy_node()
        rclpy.shutdown(context=ctx)


def core_runner(parts: Any, n: int) -> list[float]:
    """The core runner alone: wall time per view (s) of episodes 0..n-1."""
    runner = CoreRunner(parts)
    try:
        return [runner.step_s(i) for i in range(n)]
    finally:
        runner.close()


def _ms(values: Sequence[float]) -> float:
    return float(np.median(values)) * 1e3


def run(quick: bool = False, executors: Sequence[str] = ("events",), episodes: int | None = None,
        two_process: bool = True) -> dict[str, float]:
    """Every figure; ``quick``: 2 episodes per layout."""
    from avr_nodes.nodes import components

    episodes = episodes if episodes is not None else (QUICK_EPISODES if quick else EPISODES)
    if episodes < 2:
        raise ValueError(f"episodes must be >= 2 (episode 0 is the cold start, reported apart), got {episodes}")

    parts = components.load("cups")
    out: dict[str, float] = {}
    core = CoreRunner(parts)
    try:
        c = 0.0
        for kind in executors:
            first = kind == executors[0]
            suffix = "" if first else f"_{kind}"
            clock = PublishClock() if first else None
            walls, steps, core_steps = graph_in_process(parts, episodes, kind, clock, core)
            g = _ms(steps[1:])
            if first:
                c = _ms(core_steps[1:])
                out["core_step_ms"] = c
            out[f"graph_step{suffix}_ms"] = g
            # the median of the per-episode differences (same seed, same views, run back to back)
            out[f"graph_overhead{suffix}_ms"] = _ms([gs - cs for gs, cs in zip(steps[1:], core_steps[1:])])
            out[f"graph_overhead_of_medians{suffix}_ms"] = g - c  # the figure's earlier definition, for comparison
            out[f"graph_episode{suffix}_s"] = float(np.median(walls[1:]))
            out[f"graph_cold_episode{suffix}_s"] = walls[0]
            out[f"graph_cold_step{suffix}_ms"] = steps[0] * 1e3
            if clock is not None:
                for name, values in clock.hops().items():
                    out[f"graph_hop_{name}_ms"] = float(np.median(values))
    finally:
        core.close()
    if two_process:
        walls, steps = graph_two_process(parts, episodes)
        out["graph_two_process_step_ms"] = _ms(steps[1:])
        out["graph_two_process_overhead_ms"] = _ms(steps[1:]) - c
        out["graph_two_process_cold_episode_s"] = walls[0]
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--executors", nargs="+", default=["events"], choices=("events", "single", "multi"),
                    help="executors to measure (the first one gives the unsuffixed figures and the hops)")
    ap.add_argument("--episodes", type=int, help=f"episodes per layout, >= 2 (default {EPISODES}, "
                                                 f"{QUICK_EPISODES} with --quick)")
    ap.add_argument("--no-two-process", action="store_true")
    ap.add_argument("--quick", action="store_true", help="2 episodes per layout (the CI smoke)")
    a = ap.parse_args()
    if a.episodes is not None and a.episodes < 2:
        ap.error(f"--episodes must be >= 2 (episode 0 is the cold start, reported apart), got {a.episodes}")
    for k, v in run(a.quick, a.executors, a.episodes, not a.no_two_process).items():
        print(f"{k:36s} {v:10.3f}")
