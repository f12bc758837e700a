"""Benchmark of the Gymnasium environment (issue 18); not a test.

Random steps per second of ``avr/ActiveRecognition-v0`` on a scenario (default cups, the shipped settings: its
cached model is built on first use): ``--steps`` (1000) uniform random actions, resetting when an episode ends
(resets counted in the time, as an agent's loop has them). Prints ``steps_per_second`` and, with ``--profile``,
where the time goes (the cumulative seconds of the main parts: rendering, feature extraction and fusion,
reward, belief summary, reset).

    .venv/bin/python bench/bench_gym.py [--scenario cups] [--steps 1000] [--seed 0] [--profile] [--set KEY=VALUE]
"""
from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    p = str(ROOT / sub)
    if p not in sys.path:
        sys.path.insert(0, p)

import gymnasium  # noqa: E402

import avr_nodes.gym  # noqa: E402, F401  (registers the id)
from avr_nodes.core.scenario import parse_set_items  # noqa: E402

#: (label, function name as pstats prints it) of the parts reported by --profile
PARTS = (("render (pybullet model view)", "avr_sim/views.py", "render"),
         ("observe (features)", "likelihood.py", "observe"),
         ("filter step (Eq. 13-16, likelihood)", "fusion.py", "step"),
         ("reward", "rewards.py", "__call__"), ("  of it: Parzen bandwidth", "density.py", "parzen_bandwidth"),
         ("belief summary (observation)", "gym/env.py", "summarise"), ("reset (first view incl.)", "gym/env.py", "reset"))


def run(env: gymnasium.Env, steps: int) -> tuple[int, int, float]:
    resets = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
            resets += 1
    return steps, resets, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="cups")
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="scenario parameter overrides, e.g. --set reward=class_certainty --set arm=panda_turntable")
    args = ap.parse_args(argv)
    overrides = parse_set_items(args.set)
    env = gymnasium.make("avr/ActiveRecognition-v0", scenario=args.scenario, overrides=overrides)
    env.reset(seed=args.seed)
    env.action_space.seed(args.seed)
    run(env, 20)  # warm-up: caches, first renders
    prof = cProfile.Profile() if args.profile else None
    if prof:
        prof.enable()
    n, resets, sec = run(env, args.steps)
    if prof:
        prof.disable()
    print(f"scenario {args.scenario} {overrides or ''}: {n} random steps, {resets} resets, {sec:.2f} s")
    print(f"steps_per_second {n / sec:.1f}")
    if prof:
        stats = pstats.Stats(prof).stats  # type: ignore[attr-defined]
        for label, path, fn in PARTS:
            cum = sum(v[3] for k, v in stats.items() if k[2] == fn and k[0].endswith(path))
            print(f"  {label:34s} {cum:6.2f} s  ({1000 * cum / n:5.2f} ms/step)")
    env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
