"""Benchmark of the look-ahead policy's decision time on figures_cost (issue 29); not a test.

The beliefs are real ones of scenario figures_cost (its model, Gibbs likelihood, M = 6720 particles,
the Panda on its turntable pricing travel at the scenario's lambda): per class, episodes started at
seeded random poses, the belief after the first view and after a second view one random move later,
the undecided ones only (those a policy is asked about). On the same beliefs, in the same run: the
look-ahead (``core.policy.lookahead``) at the shipped budget (the scenario's
``lookahead_simulations``, ``lookahead_depth``) and at other simulation counts, and the greedy price
``info_gain_cost`` (its defaults: 12 x 3 candidates, 16 hypotheses, 256 support particles).

Figures: lookahead_decision_ms (median wall time per decision at the shipped budget),
lookahead_decision_ms_p90, lookahead_decision_cpu_ms (median process CPU time: informative when
other jobs load the machine), info_gain_cost_decision_ms (median), lookahead_vs_info_gain_cost (the
ratio of the medians, look-ahead / info_gain_cost), lookahead_simulations (the shipped budget),
lookahead_decision_ms_sims<N> (median at N simulations, for N in ``BUDGETS``: what the default
budget was chosen by), lookahead_beliefs (how many beliefs).

``--quick`` (``run(quick=True)``): two beliefs, every figure. The first run builds the figures_cost
model (about two minutes; cached after).

    .venv/bin/python bench/bench_lookahead.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    p = str(ROOT / sub)
    if p not in sys.path:
        sys.path.insert(0, p)

import numpy as np  # noqa: E402

from avr_nodes.assembly import Pipeline  # noqa: E402
from avr_nodes.core.episode import EpisodeRun  # noqa: E402
from avr_nodes.core.policy import Policy  # noqa: E402
from avr_nodes.core.scenario import Scenario  # noqa: E402
from avr_nodes.core.types import Belief  # noqa: E402

SCENARIO = "figures_cost"
#: the other simulation counts measured beside the shipped one
BUDGETS = (32, 64, 256, 512)
FIGURES = (
    "lookahead_decision_ms",
    "lookahead_decision_ms_p90",
    "lookahead_decision_cpu_ms",
    "info_gain_cost_decision_ms",
    "lookahead_vs_info_gain_cost",
    "lookahead_simulations",
    *(f"lookahead_decision_ms_sims{n}" for n in BUDGETS),
    "lookahead_beliefs",
)


def beliefs(pipeline: Pipeline, n: int, seed: int = 0) -> list[Belief]:
    """``n`` undecided beliefs of real figures_cost episodes (module docstring), classes in turn."""
    s = pipeline.scenario
    rng = np.random.default_rng(seed)
    env = pipeline.make_environment("views", seed)
    filt = pipeline.make_filter(seed)
    term = pipeline.termination()
    lo, hi = s.elevation_min_deg, s.elevation_max_deg
    out: list[Belief] = []
    k = len(pipeline.class_names)
    for episode in range(50 * n):
        if len(out) >= n:
            break
        start = np.array([rng.uniform(0.0, 360.0), rng.uniform(lo, hi)])
        run = EpisodeRun(env, pipeline.observation_model(), filt, term, episode % k, start)
        for _ in range(2):
            if run.done or len(out) >= n:
                break
            out.append(run.belief)
            move = np.array([rng.uniform(-180.0, 180.0), rng.uniform(-10.0, 10.0)])
            run.advance(move)
    return out


def _time(policy: Policy, queries: list[Belief], seed: int) -> tuple[list[float], list[float]]:
    wall, cpu = [], []
    for i, b in enumerate(queries):
        rng = np.random.default_rng(seed + i)
        t0, c0 = time.perf_counter(), time.process_time()
        policy.select(b, rng)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return wall, cpu


def run(quick: bool = False, n_beliefs: int = 12, seed: int = 0) -> dict[str, float]:
    """Every figure of the module docstring; ``quick``: two beliefs."""
    n = 2 if quick else int(n_beliefs)
    pipeline = Pipeline(Scenario.load(SCENARIO), progress=False)
    queries = beliefs(pipeline, n, seed)
    look = pipeline.make_policy("lookahead")
    wall, cpu = _time(look, queries, seed)
    greedy_wall, _ = _time(pipeline.make_policy("info_gain_cost"), queries, seed)
    out = {
        "lookahead_decision_ms": 1e3 * float(np.median(wall)),
        "lookahead_decision_ms_p90": 1e3 * float(np.quantile(wall, 0.9)),
        "lookahead_decision_cpu_ms": 1e3 * float(np.median(cpu)),
        "info_gain_cost_decision_ms": 1e3 * float(np.median(greedy_wall)),
        "lookahead_simulations": float(pipeline.scenario.lookahead_simulations),
        "lookahead_beliefs": float(len(queries)),
    }
    out["lookahead_vs_info_gain_cost"] = (
        out["lookahead_decision_ms"] / out["info_gain_cost_decision_ms"]
    )
    for budget in BUDGETS:
        other = pipeline.make_policy("lookahead", simulations=budget)
        out[f"lookahead_decision_ms_sims{budget}"] = 1e3 * float(
            np.median(_time(other, queries, seed)[0])
        )
    return {k: out[k] for k in FIGURES}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two beliefs, every figure (the CI smoke)")
    args = ap.parse_args(argv)
    for key, value in run(args.quick).items():
        print(f"{key:40s} {value:10.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
