"""Recognition quality of the Gaussian likelihood (Eq. 6) on the simulator's real cups renders.

Builds cups models with ``avr_sim.views.ModelViewRenderer`` (64x64, camera elevation 20 as in
config/cups.yaml, PCA N_c=10) for several statistics settings ("old" = statistics version 1 with
n_noisy 10, "new" = the current defaults of ``core.model.build_model`` with n_noisy 30) and runs the
same seeded episodes for each: random moves and the oracle's optimal moves (look at the imprint not
yet seen: letter at 90, digit at 270; 2.1667 mean views in theory). Prints, per setting and policy:
the recognition rate after t = 1..8 views, the mean number of views to certainty >= 0.9 (undecided
apart), wrong-certain counts (certainty >= 0.9 reached on a wrong class first, and >= 0.99 on a wrong
class at any step), and one-view checks on near-blank views (+-12 deg around 0 and 180: max, true and
largest wrong class probability; 0.25 = uniform) and on letter-only views (the two cups with that
letter should share the mass evenly).

    python tools/quality/cups_quality.py [--episodes 100] [--views 360] [--settings old,new] [--json out.json]
    python tools/quality/cups_quality.py --custom "pool:n_noisy=30;pooling=0.02"   # any build_model keys

Model views are cached in ``--cache`` (default a folder under /tmp); the model build time is printed.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    sys.path.insert(0, str(ROOT / sub))

from avr_nodes.core.episode import RenderEnvironment, run_episode  # noqa: E402
from avr_nodes.core.fusion import ParticleFilter  # noqa: E402
from avr_nodes.core.likelihood import GaussianLikelihood  # noqa: E402
from avr_nodes.core.model_build import build_model  # noqa: E402
from avr_nodes.core.policy import RandomPolicy  # noqa: E402
from avr_nodes.core.termination import Termination  # noqa: E402
from avr_nodes.core.types import PoseSpace  # noqa: E402
from avr_nodes.experiments import quality_summary, record_from_result  # noqa: E402
from avr_nodes.experiments.statistics import certain_on_wrong_class, stack_records  # noqa: E402

T_MAX = 8
THRESHOLD = 0.9

# name -> (build_model kwargs, GaussianLikelihood kwargs)
SETTINGS: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
    # Eq. 6 as the core built it before (statistics version 1) with config/cups.yaml's n_noisy 10: noisy
    # copies (pixel noise 0.02, shifts of +-1 px) drawn independently per class and view, no pose jitter
    "old": ({"n_noisy": 10, "noise_sigma": 0.02, "max_shift": 1, "pose_jitter": 0.0, "pooling": 0.0,
             "common_perturbations": False}, {}),
    # the current defaults of build_model / GaussianLikelihood (common perturbations, pose jitter 0.5, no pooling)
    "new": ({"n_noisy": 30}, {}),
    # single ingredients and alternatives, for the comparison
    "common_only": ({"n_noisy": 20, "pose_jitter": 0.0}, {}),
    "new_pool02": ({"n_noisy": 20, "pooling": 0.02}, {}),
    "new_pool05": ({"n_noisy": 20, "pooling": 0.05}, {}),
    "jitter_only": ({"n_noisy": 20, "pose_jitter": 0.5, "pooling": 0.0, "common_perturbations": False}, {}),
    "pool_only": ({"n_noisy": 20, "pose_jitter": 0.0, "pooling": 0.2, "common_perturbations": False}, {}),
    "shift2": ({"n_noisy": 20, "max_shift": 2, "pose_jitter": 0.0, "pooling": 0.0, "common_perturbations": False}, {}),
    "floor": ({"n_noisy": 20, "pose_jitter": 0.0, "pooling": 0.0, "common_perturbations": False},
              {"variance_floor": 0.05}),
}


def parse_setting(text: str) -> tuple[str, tuple[dict[str, Any], dict[str, Any]]]:
    """``name:key=value;key=value`` (build_model keys, or ``lik.``-prefixed GaussianLikelihood keys)."""
    name, _, rest = text.partition(":")
    build_kw: dict[str, Any] = {"n_noisy": 20}
    lik_kw: dict[str, Any] = {}
    for item in filter(None, rest.split(";")):
        key, _, value = item.partition("=")
        val: Any = value == "true" if value in ("true", "false") else (
            float(value) if any(ch in value for ch in ".e") else int(value))
        if key.startswith("lik."):
            lik_kw[key[4:]] = val
        else:
            build_kw[key] = val
    return name, (build_kw, lik_kw)


class OraclePolicy:
    """The optimal moves (needs the true pose): look at the imprint not yet seen -- the letter (azimuth
    90) and the digit (270); from a first view that shows neither, the letter first. Its mean views to
    certainty is the theoretical minimum 2.1667 (paper 6.1) when one good view of each imprint suffices."""

    name = "oracle_optimal"

    def __init__(self, env: RenderEnvironment) -> None:
        self.env = env
        self.targets: list[float] = []

    def select(self, belief: Any, rng: np.random.Generator) -> np.ndarray:
        az = float(self.env.true_pose[0])
        if not self.targets:
            def off(target: float) -> float:
                return abs((az - target + 180.0) % 360.0 - 180.0)

            window = 75.0  # half of the 150-degree imprint window
            first = [270.0] if off(90.0) < window else [90.0] if off(270.0) < window else [90.0, 270.0]
            self.targets = first + [90.0, 270.0] * 4
        target = self.targets.pop(0)
        d = (target - az + 180.0) % 360.0 - 180.0
        return np.array([d])


def build(renderer: Any, views: int, build_kw: dict[str, Any], seed: int) -> tuple[Any, float]:
    az = np.arange(views) * (360.0 / views)
    grids = {n: renderer.render_grid(n, az[:, None]) for n in renderer.class_names}
    index = {round(float(a), 6): i for i, a in enumerate(az)}

    def render(name: str, pose: np.ndarray) -> np.ndarray:
        return grids[name][index[round(float(pose[0]), 6)]]

    t0 = time.perf_counter()
    model = build_model(render, renderer.class_names, PoseSpace(1), az, extractor="pca", n_components=10,
                        rng=seed, progress=False, **build_kw)
    return model, time.perf_counter() - t0


def run_policy(lik: Any, renderer: Any, policy_name: str, episodes: int, seed: int) -> dict[str, Any]:
    names = renderer.class_names
    space = PoseSpace(1)
    ss = np.random.SeedSequence(seed)
    records = []
    for e, child in enumerate(ss.spawn(episodes)):
        rng_env, rng_pf, rng_pol, rng_start = (np.random.default_rng(s) for s in child.spawn(4))
        env = RenderEnvironment(renderer.render, names, space, motion_sigma=1.0, rng=rng_env)
        pf = ParticleFilter(names, space, 1440, motion_sigma=1.0, rng=rng_pf)
        policy: Any = RandomPolicy() if policy_name == "random" else OraclePolicy(env)
        cls = e % len(names)
        start = rng_start.uniform(0.0, 360.0, 1)
        res = run_episode(env, lik, pf, policy, Termination(THRESHOLD, T_MAX, len(names)), cls, start, rng_pol,
                          run_to_t_max=True)
        records.append(record_from_result(res, e, T_MAX))
    out = quality_summary(records, THRESHOLD)
    out["wrong_certain_099_episodes"] = int(np.sum(certain_on_wrong_class(*stack_records(records), 0.99)))
    return out


def one_view_checks(lik: Any, renderer: Any, seed: int) -> dict[str, float]:
    """Class posterior after one view (the exact Bayes posterior on a dense pose grid)."""
    rng = np.random.default_rng(seed)
    names = renderer.class_names
    grid = np.arange(0.0, 360.0, 0.5)
    cls = np.repeat(np.arange(len(names)), grid.size)
    poses = np.tile(grid, len(names))[:, None]

    def posterior(img: np.ndarray) -> np.ndarray:
        ll = lik.log_likelihood(lik.observe(img), cls, poses).reshape(len(names), -1)
        m = ll.max()
        p = np.exp(ll - m).sum(axis=1)
        return p / p.sum()

    blank_max, blank_wrong, blank_true, letter_pair, letter_split = [], [], [], [], []
    for _ in range(24):
        c = int(rng.integers(len(names)))
        # imprint-free views: within +-12 deg of 0 or 180 (outside both 150-deg imprint windows)
        az = float(rng.choice([0.0, 180.0]) + rng.uniform(-12.0, 12.0))
        p = posterior(renderer.render(names[c], [az]))
        blank_max.append(float(p.max()))
        blank_true.append(float(p[c]))
        blank_wrong.append(float(np.delete(p, c).max()))
        az = float(90.0 + rng.uniform(-40.0, 40.0))  # the letter only
        p = posterior(renderer.render(names[c], [az]))
        same = [i for i, n in enumerate(names) if n[0] == names[c][0]]
        letter_pair.append(float(p[same].sum()))
        letter_split.append(float(abs(p[same[0]] - p[same[1]])))
    return {"blank_view_max_prob_mean": float(np.mean(blank_max)), "blank_view_max_prob_max": float(np.max(blank_max)),
            "blank_view_true_prob_mean": float(np.mean(blank_true)),
            "blank_view_wrong_prob_max": float(np.max(blank_wrong)),
            "letter_view_pair_mass_mean": float(np.mean(letter_pair)),
            "letter_view_pair_split_mean": float(np.mean(letter_split))}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=24, help="episodes per policy and setting (classes cycle)")
    ap.add_argument("--views", type=int, default=360, help="model views per class (360 or 120)")
    ap.add_argument("--settings", default="old,new", help=f"comma-separated, from {sorted(SETTINGS)}")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--elevation", type=float, default=20.0, help="camera elevation (config/cups.yaml: 20)")
    ap.add_argument("--n-noisy", type=int, default=None, help="override n_noisy of every setting")
    ap.add_argument("--cache", default="/tmp/avr_quality_cache", help="model-view cache folder")
    ap.add_argument("--json", default=None, help="also write the results here")
    ap.add_argument("--custom", action="append", default=[],
                    help="extra setting 'name:key=value;...' (build_model keys, lik.-prefixed likelihood keys)")
    args = ap.parse_args(argv)
    from avr_sim.views import ModelViewRenderer

    out: dict[str, Any] = {"views": args.views, "episodes": args.episodes, "seed": args.seed, "settings": {}}
    out["elevation"] = args.elevation
    with ModelViewRenderer("cups", 64, 64, cache_dir=args.cache, fixed_elevation=args.elevation) as renderer:
        t0 = time.perf_counter()
        for n in renderer.class_names:
            renderer.render_grid(n, (np.arange(args.views) * (360.0 / args.views))[:, None])
        print(f"model views rendered or loaded in {time.perf_counter() - t0:.1f} s")
        table = dict(SETTINGS)
        order = [n for n in args.settings.split(",") if n]
        for text in args.custom:
            name, value = parse_setting(text)
            table[name] = value
            order.append(name)
        for name in order:
            if name not in table:
                raise SystemExit(f"unknown setting {name!r}; choose from {sorted(table)} or pass --custom")
            build_kw, lik_kw = table[name]
            if args.n_noisy is not None:
                build_kw = dict(build_kw, n_noisy=args.n_noisy)
            model, t_build = build(renderer, args.views, build_kw, args.seed)
            lik = GaussianLikelihood(model, **lik_kw)
            row: dict[str, Any] = {"build_s": round(t_build, 2), "build": build_kw, "likelihood": lik_kw}
            row["one_view"] = one_view_checks(lik, renderer, args.seed)
            for pol in ("random", "oracle"):
                row[pol] = run_policy(lik, renderer, pol, args.episodes, args.seed)
            out["settings"][name] = row
            print(f"\n== {name}: build {t_build:.1f} s  {build_kw} {lik_kw}")
            print("  one view:", {k: round(v, 3) for k, v in row["one_view"].items()})
            for pol in ("random", "oracle"):
                r = row[pol]
                print(f"  {pol:7s} rate t=1..8 {r['rate_at_t']}  views {r['mean_views']:.2f}  undecided "
                      f"{r['undecided']}  wrong-first-certain {r['wrong_first_certain']}  wrong>=0.99 "
                      f"{r['wrong_certain_099_episodes']} / {r['episodes']}")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
