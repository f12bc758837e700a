"""Benchmark of the experiment harness (issue 8); not a test.

Runs the cups scenario through ``avr_nodes.experiments`` (the core episode runner, model and experience
from the pipeline cache; the first run builds them) with a few episodes per class on every core.

Figures:
- experiment_cups_episode_ms_{rl,random,info_gain}: median wall time of one evaluation episode
  (T_max = 8 views, run to T_max) in a worker, per policy.
- experiment_cups_quick_s: wall time of the quick run (3 policies x 4 classes x E episodes).
- experiment_cups_full_table_estimate_s: the full cups table (19 rl settings + random + info_gain,
  250 episodes per class) extrapolated from the medians over the workers used; an estimate, the
  measured full-table times are in docs/results/.
- experiment_cups_rl_over_random / experiment_cups_info_gain_over_random: the median episode of a planning
  policy over the random baseline's (same run, same episodes).

``--quick``: one episode per class and policy instead of four.

    .venv/bin/python bench/bench_experiment.py [--quick]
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

import numpy as np  # noqa: E402

from avr_nodes import experiments as ex  # noqa: E402
from avr_nodes.experiments.cli import DEFAULT_SOURCE  # noqa: E402

EPISODES_PER_CLASS = 4
QUICK_EPISODES_PER_CLASS = 1
FIGURES = ("experiment_cups_episode_ms_rl", "experiment_cups_episode_ms_random", "experiment_cups_episode_ms_info_gain",
           "experiment_cups_quick_s", "experiment_cups_full_table_estimate_s", "experiment_cups_rl_over_random",
           "experiment_cups_info_gain_over_random")


def run(quick: bool = False) -> dict[str, float]:
    """Every figure; ``quick``: one episode per class and policy."""
    epc = QUICK_EPISODES_PER_CLASS if quick else EPISODES_PER_CLASS
    workers = min(2, os.cpu_count() or 1)
    spec = ex.SourceSpec(DEFAULT_SOURCE, {"scenario": "cups"})
    settings = ex.default_settings("cups")
    source = spec.build()
    for s in settings:  # model and experience: cached (built on the first run), not timed
        source.prepare(s)
    t0 = time.perf_counter()
    records = ex.run_episodes(spec, source, settings, epc, seed=0, workers=workers, progress=False)
    wall = time.perf_counter() - t0
    out: dict[str, float] = {}
    for s, recs in records.items():
        out[f"experiment_cups_episode_ms_{s.policy}"] = 1000.0 * float(np.median([r.seconds for r in recs]))
    full = 250 * 4 * (19 * out["experiment_cups_episode_ms_rl"] + out["experiment_cups_episode_ms_random"]
                      + out["experiment_cups_episode_ms_info_gain"]) / 1000.0 / workers
    out["experiment_cups_quick_s"] = wall
    out["experiment_cups_full_table_estimate_s"] = full
    for policy in ("rl", "info_gain"):
        out[f"experiment_cups_{policy}_over_random"] = (out[f"experiment_cups_episode_ms_{policy}"]
                                                       / out["experiment_cups_episode_ms_random"])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one episode per class and policy (the CI smoke)")
    for key, value in run(ap.parse_args(argv).quick).items():
        print(f"{key:40s} {value:10.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
