#!/usr/bin/env python3
"""Simulation benchmarks: median ms per model view (object alone) and per episode step (move + IK + render
with the arm in the scene), both at 64x64 mono8.

Figures: ``model_view_ms_64`` (goal <= 10), ``episode_step_ms_64`` (goal <= 40), plus
``model_view_ms_128``, ``ik_warm_ms`` (IK alone from the previous solution, noisy moves) and
``episode_step_over_model_view_64`` (the step's median over the object-alone render's, same run: what the arm,
the table and the IK add to an image). ``--quick``: 5 renders, steps and IK solutions instead of 200 / 200 / 100.

    .venv/bin/python bench/bench_sim.py [--quick]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    if str(ROOT / sub) not in sys.path:
        sys.path.insert(0, str(ROOT / sub))

import numpy as np  # noqa: E402

FIGURES = ("model_view_ms_64", "model_view_ms_128", "episode_step_ms_64", "ik_warm_ms", "episode_step_over_model_view_64")

def _median_ms(times: list[float]) -> float:
    return float(np.median(times) * 1000.0)


def run(quick: bool = False) -> dict[str, float]:
    from avr_sim.simulator import Simulator
    from avr_sim.views import ModelViewRenderer

    n_views, n_steps, n_ik = (5, 5, 5) if quick else (200, 200, 100)
    out: dict[str, float] = {}
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as cache:
        for size in (64, 128):
            with ModelViewRenderer("cups", width=size, height=size, cache_dir=cache) as views:
                views.render("A1", [0.0, 30.0])  # load the object and its texture once
                times = []
                for _ in range(n_views):
                    pose = [rng.uniform(0, 360), rng.uniform(10, 80)]
                    t = time.perf_counter()
                    views.render("A1", pose)
                    times.append(time.perf_counter() - t)
            out[f"model_view_ms_{size}"] = _median_ms(times)
        with Simulator("cups", dims=2, seed=0, motion_sigma_deg=2.0, width=64, height=64, cache_dir=cache) as sim:
            sim.reset(0, [0.0, 45.0])
            steps, iks = [], []
            for _ in range(n_steps):
                action = [rng.uniform(-30, 30), float(np.clip(rng.uniform(-10, 10), 12 - sim.target_pose[1],
                                                              78 - sim.target_pose[1]))]
                t = time.perf_counter()
                sim.move(action)
                steps.append(time.perf_counter() - t)
                ik = sim.scene.last_ik
                iks.append(ik.starts == 1)
            out["episode_step_ms_64"] = _median_ms(steps)
            ik_times = []
            for _ in range(n_ik):
                action = [rng.uniform(-5, 5), float(np.clip(rng.uniform(-3, 3), 12 - sim.target_pose[1],
                                                            78 - sim.target_pose[1]))]
                t = time.perf_counter()
                sim.move_without_image(action)
                ik_times.append(time.perf_counter() - t)
            out["ik_warm_ms"] = _median_ms(ik_times)
    out["episode_step_over_model_view_64"] = out["episode_step_ms_64"] / out["model_view_ms_64"]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a few renders, steps and IK solutions (the CI smoke)")
    for key, value in run(ap.parse_args(argv).quick).items():
        print(f"{key:34s} {value:10.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
