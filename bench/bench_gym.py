"""Benchmark of the Gymnasium environment (issue 18); not a test.

Random steps per second of ``avr/ActiveRecognition-v0`` on a scenario (default cups, the shipped settings: its
cached model is built on first use): ``--steps`` (1000) uniform random actions, resetting when an episode ends
(resets counted in the time, as an agent's loop has them). The baseline, in the same run: the same number of
random moves on the core episode (``core.episode.EpisodeRun`` on the same pipeline's views environment, filter and
termination), without what the environment adds (action check and clipping, reward, belief summary, info),
in blocks of 50 steps taken in turn with the environment's.

Figures: gym_steps_per_second, gym_resets (episodes ended and reset within the steps), gym_core_steps_per_second,
gym_core_resets, gym_step_time_over_core (the environment's time per step / the core's). With ``--profile`` it
also prints where the environment's time goes (the cumulative seconds of the main parts: rendering, feature
extraction and fusion, reward, belief summary, reset). ``--quick``: 10 steps after 5 of warm-up.

    .venv/bin/python bench/bench_gym.py [--scenario cups] [--steps 1000] [--seed 0] [--profile] [--set KEY=VALUE]
                                         [--quick]
"""
from __future__ import annotations

import argparse
import copy
import cProfile
import pstats
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    p = str(ROOT / sub)
    if p not in sys.path:
        sys.path.insert(0, p)

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402

import avr_nodes.gym  # noqa: E402, F401  (registers the id)
from avr_nodes.assembly import Pipeline  # noqa: E402
from avr_nodes.core.episode import EpisodeRun  # noqa: E402
from avr_nodes.core.scenario import parse_set_items  # noqa: E402
from avr_nodes.core.training import random_start_pose  # noqa: E402

STEPS = 1000
WARMUP = 20
QUICK_STEPS, QUICK_WARMUP = 10, 5
BLOCK = 50  # steps of the environment, then as many of the baseline, in turn
FIGURES = ("gym_steps_per_second", "gym_resets", "gym_core_steps_per_second", "gym_core_resets",
           "gym_step_time_over_core")
#: (label, function name as pstats prints it) of the parts reported by --profile
PARTS = (("render (pybullet model view)", "avr_sim/views.py", "render"),
         ("observe (features)", "likelihood.py", "observe"),
         ("filter step (Eq. 13-16, likelihood)", "fusion.py", "step"),
         ("reward", "rewards.py", "__call__"), ("  of it: Parzen bandwidth", "density.py", "parzen_bandwidth"),
         ("belief summary (observation)", "gym/env.py", "summarise"), ("reset (first view incl.)", "gym/env.py", "reset"))


def gym_steps(env: gymnasium.Env, steps: int) -> tuple[int, float]:
    """``steps`` random actions on ``env``, resetting it when an episode ends: (resets, seconds)."""
    resets = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
            resets += 1
    return resets, time.perf_counter() - t0


class CoreEpisodes:
    """The baseline: random moves on the core episode of ``pipeline``, a new episode (random class and start pose)
    whenever one ends."""

    def __init__(self, pipeline: Pipeline, action_space: gymnasium.spaces.Space, seed: int) -> None:
        self.pipeline = pipeline
        self.space = pipeline.scenario.space
        self.action_space = action_space
        self.rng = np.random.default_rng(seed)
        self.env = pipeline.make_environment("views", seed)
        self.observation_model = pipeline.observation_model()
        self.filter = pipeline.make_filter(seed)
        self.termination = pipeline.termination()
        self.run = self._start()

    def _start(self) -> EpisodeRun:
        cls = int(self.rng.integers(len(self.pipeline.class_names)))
        return EpisodeRun(self.env, self.observation_model, self.filter, self.termination, cls,
                          random_start_pose(self.space, self.rng))

    def steps(self, steps: int) -> tuple[int, float]:
        """``steps`` random moves (a step on an episode already over at its first view only ends it, as in the
        environment): (resets, seconds)."""
        resets = 0
        t0 = time.perf_counter()
        for _ in range(steps):
            if not self.run.done:
                self.run.advance(np.asarray(self.action_space.sample(), dtype=np.float64))
            if self.run.done:
                self.run = self._start()
                resets += 1
        return resets, time.perf_counter() - t0


def run(quick: bool = False, scenario: str = "cups", steps: int | None = None, seed: int = 0,
        overrides: Mapping[str, Any] | None = None, profile: cProfile.Profile | None = None) -> dict[str, float]:
    """Every figure (``profile``: enabled around the environment's timed steps only)."""
    n = steps if steps is not None else (QUICK_STEPS if quick else STEPS)
    warmup = QUICK_WARMUP if quick else WARMUP
    env = gymnasium.make("avr/ActiveRecognition-v0", scenario=scenario, overrides=dict(overrides or {}))
    try:
        env.reset(seed=seed)
        env.action_space.seed(seed)
        core_space = copy.deepcopy(env.action_space)  # the same box, its own random stream
        core_space.seed(seed)
        core = CoreEpisodes(env.unwrapped.pipeline, core_space, seed)  # type: ignore[attr-defined]
        gym_steps(env, warmup)  # caches, first renders
        core.steps(warmup)
        resets = core_resets = 0
        sec = core_sec = 0.0
        done = 0
        while done < n:  # alternating blocks: a slow stretch of the machine hits both sides
            block = min(BLOCK, n - done)
            if profile is not None:
                profile.enable()
            r, t = gym_steps(env, block)
            if profile is not None:
                profile.disable()
            cr, ct = core.steps(block)
            resets, sec, core_resets, core_sec = resets + r, sec + t, core_resets + cr, core_sec + ct
            done += block
    finally:
        env.close()
    return {"gym_steps_per_second": n / sec, "gym_resets": float(resets),
            "gym_core_steps_per_second": n / core_sec, "gym_core_resets": float(core_resets),
            "gym_step_time_over_core": sec / core_sec}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="cups")
    ap.add_argument("--steps", type=int, help=f"random steps (default {STEPS}, {QUICK_STEPS} with --quick)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--quick", action="store_true", help="a few steps (the CI smoke)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="scenario parameter overrides, e.g. --set reward=class_certainty --set arm=panda_turntable")
    args = ap.parse_args(argv)
    if args.steps is not None and args.steps < 1:
        ap.error(f"--steps must be >= 1, got {args.steps}")
    overrides = parse_set_items(args.set)
    prof = cProfile.Profile() if args.profile else None
    fig = run(args.quick, args.scenario, args.steps, args.seed, overrides, prof)
    n = args.steps if args.steps is not None else (QUICK_STEPS if args.quick else STEPS)
    print(f"scenario {args.scenario}{f' {overrides}' if overrides else ''}: {n} random steps, {fig['gym_resets']:.0f} resets, "
          f"{n / fig['gym_steps_per_second']:.2f} s")
    print(f"steps_per_second {fig['gym_steps_per_second']:.1f} (the core episode: "
          f"{fig['gym_core_steps_per_second']:.1f}, {fig['gym_core_resets']:.0f} resets; the environment's step "
          f"takes {fig['gym_step_time_over_core']:.2f} x the core's)")
    if prof:
        stats = pstats.Stats(prof).stats  # type: ignore[attr-defined]
        for label, path, fn in PARTS:
            cum = sum(v[3] for k, v in stats.items() if k[2] == fn and k[0].endswith(path))
            print(f"  {label:34s} {cum:6.2f} s  ({1000 * cum / n:5.2f} ms/step)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
