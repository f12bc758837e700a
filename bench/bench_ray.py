"""Benchmark of the Ray backend (issue 19); not a test.

The same cups episodes (the scenario's own model, experience base and T_max; the first run builds them into the
cache) on the local process pool and on a local loopback Ray instance of 1 and of 2 CPUs. Only the episode phase
is timed (``run_episodes``), not starting Ray or preparing the settings.

Figures:
- ray_bench_episodes: evaluation episodes per run (rl and random, 4 classes, E per class).
- local_{1,2}w_eps, ray_{1,2}w_eps: episodes per second.
- ray_scaling_2w_over_1w: ray_2w_eps / ray_1w_eps (on an idle 2-core machine it should be >= 1.7).
- ray_overhead_ms_per_episode: (ray 1 CPU - local 1 worker) wall time per episode: what Ray adds per episode
  (task submission, transfer, the worker's first source build) at the chunk size the backend uses.
- ray_empty_task_ms: the round trip of one empty Ray task (the floor of the per-task cost).
- load_1min: the machine's 1-minute load average when the run started (other work on the cores).
- episode_ms: the mean wall time of one episode on the local pool of 1 worker (how much work a task is).

``--quick``: one episode per class and policy, 5 empty tasks instead of 50.

Usage: ``.venv/bin/python bench/bench_ray.py [EPISODES_PER_CLASS] [--policies rl,random] [--quick]`` (default 16 and rl,random;
cups episodes take about 0.1 s, the worst case for the per-task overhead and the workers' start; ``--policies
info_gain`` gives episodes of about a second, closer to the paper-size runs a cluster is for).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    p = str(ROOT / sub)
    if p not in sys.path:
        sys.path.insert(0, p)
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ["RAY_USAGE_STATS_ENABLED"] = "0"

from avr_nodes import experiments as ex  # noqa: E402
from avr_nodes.experiments.backends import EpisodeBackend, PoolBackend  # noqa: E402
from avr_nodes.experiments.cli import DEFAULT_SOURCE  # noqa: E402
from avr_nodes.experiments.ray_backend import RayBackend, RaySettings  # noqa: E402

EPISODES_PER_CLASS, QUICK_EPISODES_PER_CLASS = 16, 1
FIGURES = ("load_1min", "local_1w_eps", "local_2w_eps", "ray_1w_eps", "ray_2w_eps", "ray_empty_task_ms",
           "ray_bench_episodes", "episode_ms", "ray_scaling_2w_over_1w", "ray_overhead_ms_per_episode")


def _episodes_per_second(backend: EpisodeBackend, spec: ex.SourceSpec, source: ex.EpisodeSource,
                         settings: list[ex.Setting], epc: int) -> tuple[float, int]:
    t0 = time.perf_counter()
    out = ex.run_episodes(spec, source, settings, epc, seed=0, workers=1, progress=False, backend=backend)
    n = sum(len(v) for v in out.values())
    return n / (time.perf_counter() - t0), n


def run(quick: bool = False, epc: int | None = None, policies: tuple[str, ...] = ("rl", "random")
        ) -> dict[str, float]:
    """Every figure; ``quick``: one episode per class and policy, 5 empty tasks."""
    epc = epc if epc is not None else (QUICK_EPISODES_PER_CLASS if quick else EPISODES_PER_CLASS)
    n_empty = 5 if quick else 50
    load = os.getloadavg()[0]
    spec = ex.SourceSpec(DEFAULT_SOURCE, {"scenario": "cups"})
    settings = [ex.Setting(p) for p in policies]
    source = spec.build()
    for s in settings:
        source.prepare(s)
    out: dict[str, float] = {"load_1min": load}
    for w in (1, 2):
        out[f"local_{w}w_eps"], n = _episodes_per_second(PoolBackend(w), spec, source, settings, epc)
    for w in (1, 2):
        with RayBackend(RaySettings(num_cpus=w, object_store_memory=200_000_000)) as backend:
            out[f"ray_{w}w_eps"], n = _episodes_per_second(backend, spec, source, settings, epc)
            if w == 1:
                import ray

                noop = ray.remote(num_cpus=1)(_noop)
                ray.get(noop.remote(), timeout=120)  # a warm worker
                t0 = time.perf_counter()
                for _ in range(n_empty):
                    ray.get(noop.remote(), timeout=120)
                out["ray_empty_task_ms"] = (time.perf_counter() - t0) / n_empty * 1000.0
    out["ray_bench_episodes"] = float(n)
    out["episode_ms"] = 1000.0 / out["local_1w_eps"]
    out["ray_scaling_2w_over_1w"] = out["ray_2w_eps"] / out["ray_1w_eps"]
    out["ray_overhead_ms_per_episode"] = (1.0 / out["ray_1w_eps"] - 1.0 / out["local_1w_eps"]) * 1000.0
    return out


def _noop() -> None:
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="the Ray backend against the local pool, 1 and 2 workers")
    ap.add_argument("episodes_per_class", nargs="?", type=int,
                    help=f"default {EPISODES_PER_CLASS}, {QUICK_EPISODES_PER_CLASS} with --quick")
    ap.add_argument("--policies", default="rl,random", help="comma-separated policies (default rl,random)")
    ap.add_argument("--quick", action="store_true", help="one episode per class and policy (the CI smoke)")
    a = ap.parse_args(argv)
    epc = a.episodes_per_class if a.episodes_per_class is not None else (
        QUICK_EPISODES_PER_CLASS if a.quick else EPISODES_PER_CLASS)
    if epc < 1:
        ap.error(f"EPISODES_PER_CLASS must be >= 1, got {epc}")
    print(f"policies: {a.policies}, {epc} episodes per class")
    figures = run(a.quick, epc, tuple(p for p in a.policies.split(",") if p))
    for k, v in figures.items():
        print(f"{k}: {v:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
