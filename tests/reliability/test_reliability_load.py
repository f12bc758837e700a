"""Reliability under load: with both cores busy, the decisions for fixed seeds stay those of the core runner.

Two CPU-burning subprocesses (started here, stopped by their pid) keep every core busy while the node
graph (own rclpy.Context, MultiThreadedExecutor, synthetic scenario) runs episodes; the moves, views,
certainties and decisions must equal core ``run_episode`` with the same seeds. Scheduling may change the
order in which callbacks run, never the result.
"""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from rclpy.parameter import Parameter

from avr_nodes.core.episode import run_episode
from avr_nodes.nodes.planner import PlannerNode, make_graph_nodes
from support.nodes_harness import FakeSimulator, make_environment, spinning, synthetic_components

pytestmark = pytest.mark.ros

BURN = "while True:\n    pass\n"


@pytest.fixture
def busy_cores():
    procs = [subprocess.Popen([sys.executable, "-c", BURN]) for _ in range(max(2, os.cpu_count() or 2))]
    try:
        yield [p.pid for p in procs]
    finally:
        for p in procs:  # stopped by pid, each one we started
            os.kill(p.pid, 15)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.kill(p.pid, 9)
                p.wait()


def _cpu_ticks(pid: int) -> int:
    """User + system CPU time (clock ticks) the process has used."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(") ", 1)[1].split()
    return int(fields[11]) + int(fields[12])


@pytest.mark.parametrize("policy", ["random", "info_gain"])
def test_decisions_for_fixed_seeds_do_not_change_with_both_cores_busy(ros_context, busy_cores, policy):
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, policy, simulator_factory=FakeSimulator)
    planner = PlannerNode(parts, context=ros_context, parameter_overrides=[Parameter("step_timeout", value=60.0)])
    seeds = (21, 22, 23)
    ticks = [_cpu_ticks(pid) for pid in busy_cores]
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph(timeout=60.0)
        graph = [planner.run_episode(i, s) for i, s in enumerate(seeds)]
    assert all(_cpu_ticks(pid) > t for pid, t in zip(busy_cores, ticks))  # the burners ran all along
    for i, (seed, g) in enumerate(zip(seeds, graph)):
        cls, start = parts.episode_start(seed, i)
        rngs = parts.episode_rngs(seed)
        core = run_episode(make_environment(rngs["env_seed"]), parts.likelihood, parts.make_filter(rngs["fusion"]),
                           parts.make_policy(policy), parts.termination, cls, start, rngs["policy"])
        assert len(g.steps) == core.n_views
        np.testing.assert_allclose(np.array(g.moves).reshape(-1, 1), core.actions.reshape(-1, 1), atol=1e-9)
        np.testing.assert_allclose([s.certainty for s in g.steps], [s.certainty for s in core.steps], atol=1e-9)
        assert g.decision.class_name == parts.class_names[core.final.top_class]
        assert g.decision.reason == core.reason
