"""Benchmark of the node graph (issue 6); not a test.

The cups scenario (model and experience from the cache, built on first use) with the random policy, so the
policy's own cost does not dominate: the same episodes (same seeds) run

- through the whole graph in one process (avr_sim's simulator node and the five avr_nodes nodes on a
  MultiThreadedExecutor, messages through DDS on this machine), and
- through ``core.episode.run_episode`` on a Simulator of the same settings.

Figures: graph_step_ms (median wall time per view in the graph), core_step_ms (the same in the core
runner), graph_overhead_ms (their difference: conversions, DDS and the lock-step hand-offs per view),
graph_episode_s (median episode wall time in the graph).
"""
from __future__ import annotations

import os
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    p = str(ROOT / sub)
    if p not in sys.path:
        sys.path.insert(0, p)

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))

import numpy as np  # noqa: E402

SEEDS = tuple(range(8))


def _core_simulator(st: dict):
    from avr_sim.simulator import Simulator, simulator_arguments

    return Simulator(**simulator_arguments(st))


def run() -> dict[str, float]:
    import rclpy
    from rclpy.executors import MultiThreadedExecutor

    from avr_nodes.core.episode import run_episode
    from avr_nodes.nodes import components
    from avr_nodes.nodes.planner import PlannerNode, make_graph_nodes

    parts = components.load("cups")
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    nodes = make_graph_nodes(parts, ctx, "random")
    planner = PlannerNode(parts, context=ctx)
    ex = MultiThreadedExecutor(context=ctx)
    for n in (*nodes, planner):
        ex.add_node(n)
    th = threading.Thread(target=ex.spin, daemon=True)
    th.start()
    graph_step, graph_episode = [], []
    try:
        planner.wait_for_graph()
        for i, seed in enumerate(SEEDS):
            t0 = time.perf_counter()
            res = planner.run_episode(i, seed)
            dt = time.perf_counter() - t0
            graph_episode.append(dt)
            graph_step.append(dt / len(res.steps))
    finally:
        ex.shutdown()
        th.join(timeout=5)
        for n in (*nodes, planner):
            n.destroy_node()
        rclpy.shutdown(context=ctx)
    env = _core_simulator(parts.simulator_settings)
    policy = parts.make_policy("random")
    core_step = []
    try:
        for i, seed in enumerate(SEEDS):
            cls, start = parts.episode_start(seed, i)
            rngs = parts.episode_rngs(seed)
            env.rng = np.random.default_rng(rngs["env_seed"])
            t0 = time.perf_counter()
            res = run_episode(env, parts.likelihood, parts.make_filter(rngs["fusion"]), policy, parts.termination,
                              cls, start, rngs["policy"])
            core_step.append((time.perf_counter() - t0) / res.n_views)
    finally:
        env.close()
    g, c = float(np.median(graph_step)) * 1e3, float(np.median(core_step)) * 1e3
    return {"graph_step_ms": g, "core_step_ms": c, "graph_overhead_ms": g - c,
            "graph_episode_s": float(np.median(graph_episode))}


if __name__ == "__main__":
    print(run())
