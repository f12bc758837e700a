"""Recognition quality of the Gibbs likelihood (Eq. 5) on the simulator's 2-D `figures` renders.

Builds a hemisphere model (64x64, PCA with N_c components, grid ``--az-step`` x ``--el-step`` degrees
over the elevation band), calibrates mu (``core.likelihood.estimate_gibbs_mu``) from views at
random off-grid poses with image noise (disjoint from the model views), and runs the same seeded
random-move episodes for the scenario pipeline's ``gibbs_mu: 0`` rule (old) and mu in
{mu_hat / 2, mu_hat, 2 mu_hat} (or ``--mu`` values), with random moves and (``--policies random,turn``)
a fixed "turn" policy (first move 180 degrees of azimuth, then random): the ceiling a planner can
reach on figures whose items show from opposite sides. Prints the rate
after t = 1..T_max, the mean views to certainty 0.9, undecided and wrong-certain counts.

    python tools/quality/figures_quality.py [--nc 5,20] [--episodes 40] [--noise 5]

``--scenario-mu`` instead calibrates the ``gibbs_mu`` of ``avr_nodes/config/figures.yaml``: it builds (or
loads from ``$AVR_CACHE_DIR``) the scenario pipeline's own model for each N_c (the same cache file the
experiment uses), draws ``--calibration-views`` views of known class at random continuous poses from the
pipeline's training environment (uniform background, the scenario's motion and image noise: disjoint
from the model grid) and prints mu from ``estimate_gibbs_mu`` ("calibrated"; Eq. 5's "ml" beside it).

    python tools/quality/figures_quality.py --scenario-mu --nc 5,20 [--set image_noise_sigma=8]
"""
from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    sys.path.insert(0, str(ROOT / sub))

from model_grid import model_grid  # noqa: E402

from avr_nodes.core.episode import RenderEnvironment, run_episode  # noqa: E402
from avr_nodes.core.fusion import ParticleFilter  # noqa: E402
from avr_nodes.core.likelihood import GibbsLikelihood, estimate_gibbs_mu  # noqa: E402
from avr_nodes.core.model_build import build_model  # noqa: E402
from avr_nodes.core.policy import RandomPolicy  # noqa: E402
from avr_nodes.core.termination import Termination  # noqa: E402
from avr_nodes.core.types import PoseSpace  # noqa: E402
from avr_nodes.experiments import quality_summary, record_from_result  # noqa: E402

THRESHOLD = 0.9


class TurnPolicy(RandomPolicy):
    """First move: half a turn in azimuth (the other side of the figure); then random moves."""

    name = "turn"

    def __init__(self) -> None:
        self.moves = 0

    def select(self, belief: Any, rng: np.random.Generator) -> np.ndarray:
        self.moves += 1
        return np.array([180.0, 0.0]) if self.moves == 1 else super().select(belief, rng)


POLICIES = {"random": RandomPolicy, "turn": TurnPolicy}


def noisy(img: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    if sigma <= 0:
        return img
    return np.clip(np.rint(img + rng.normal(0.0, sigma, img.shape)), 0, 255).astype(np.uint8)


def run(lik: Any, renderer: Any, space: PoseSpace, episodes: int, seed: int, t_max: int, noise: float,
        n_particles: int, policy: str = "random") -> dict[str, Any]:
    names = renderer.class_names
    records = []
    for e, child in enumerate(np.random.SeedSequence(seed).spawn(episodes)):
        r_env, r_pf, r_pol, r_start = (np.random.default_rng(s) for s in child.spawn(4))
        env = RenderEnvironment(renderer.render, names, space, motion_sigma=1.0, rng=r_env, image_noise_sigma=noise)
        pf = ParticleFilter(names, space, n_particles, motion_sigma=1.0, rng=r_pf)
        cls = e % len(names)
        lo, hi = space.elevation_range
        start = np.array([r_start.uniform(0, 360), r_start.uniform(lo, hi)])
        res = run_episode(env, lik, pf, POLICIES[policy](), Termination(THRESHOLD, t_max, len(names)), cls, start, r_pol,
                          run_to_t_max=True)
        records.append(record_from_result(res, e, t_max))
    return quality_summary(records, THRESHOLD)


def scenario_mu(ncs: list[int], n_views: int, seed: int, overrides: dict[str, Any]) -> dict[str, Any]:
    """Calibrated mu of the figures scenario's own model for each N_c (see the module docstring)."""
    from avr_nodes.assembly import Pipeline
    from avr_nodes.core.scenario import Scenario
    from avr_nodes.core.training import random_start_pose

    out: dict[str, Any] = {}
    for nc in ncs:
        scenario = Scenario.load("figures").replace(n_components=nc, **overrides)
        pipe = Pipeline(scenario, progress=True)
        try:
            t0 = time.perf_counter()
            model = pipe.model()
            t_model = time.perf_counter() - t0
            env = pipe.make_environment("views", np.random.default_rng([seed, 31]), training=True)
            rng = np.random.default_rng([seed, 32])
            cls = np.arange(n_views) % model.n_classes
            poses = [random_start_pose(scenario.space, rng) for _ in range(n_views)]
            imgs = [env.reset(int(c), q) for c, q in zip(cls, poses, strict=True)]
            true_poses = np.array(poses)  # reset() puts the camera at the start pose (no motion noise)
            mu = estimate_gibbs_mu(model, imgs, cls)
            mu_ml = estimate_gibbs_mu(model, imgs, cls, true_poses, method="ml")
        finally:
            pipe.close()
        out[str(nc)] = {"mu": mu, "mu_ml": mu_ml, "model_s": t_model, "views": n_views}
        print(f"N_c {nc}: calibrated gibbs_mu {mu:.4g} (Eq. 5 ML {mu_ml:.4g}) from {n_views} training-side views; "
              f"model {t_model:.1f} s ({pipe.model_path().name})", flush=True)
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--nc", default="5,20", help="comma-separated N_c values")
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--az-step", type=float, default=5.0)
    ap.add_argument("--el-step", type=float, default=10.0)
    ap.add_argument("--noise", type=float, default=5.0, help="Gaussian image noise of the observations (grey levels)")
    ap.add_argument("--mu", default="", help="comma-separated mu values instead of mu_hat x {0.5, 1, 2}")
    ap.add_argument("--t-max", type=int, default=8)
    ap.add_argument("--particles", type=int, default=6720)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--policies", default="random", help="comma-separated among random,turn")
    ap.add_argument("--cache", default="/tmp/avr_quality_cache")
    ap.add_argument("--json", default=None)
    ap.add_argument("--scenario-mu", action="store_true",
                    help="calibrate gibbs_mu of the figures scenario's own model for each --nc, then stop")
    ap.add_argument("--calibration-views", type=int, default=200)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="--scenario-mu: override a scenario parameter (repeatable)")
    args = ap.parse_args(argv)
    if args.scenario_mu:
        overrides: dict[str, Any] = {}
        for kv in args.set:
            key, sep, value = kv.partition("=")
            if not sep:
                raise SystemExit(f"--set takes KEY=VALUE, got {kv!r}")
            overrides[key] = json.loads(value) if value[:1] in "0123456789-[{" else value
        res = scenario_mu([int(x) for x in args.nc.split(",")], args.calibration_views, args.seed, overrides)
        if args.json:
            Path(args.json).write_text(json.dumps(res, indent=1))
        return res
    from avr_sim.views import ModelViewRenderer

    space = PoseSpace(2)
    lo, hi = space.elevation_range
    az, el, grid = model_grid(space, args.az_step, args.el_step)
    out: dict[str, Any] = {"grid": [args.az_step, args.el_step], "noise": args.noise, "results": {}}
    with ModelViewRenderer("figures", 64, 64, cache_dir=args.cache) as renderer:
        t0 = time.perf_counter()
        grids = {n: renderer.render_grid(n, grid) for n in renderer.class_names}
        print(f"{grid.shape[0]} model views per class rendered or loaded in {time.perf_counter() - t0:.1f} s")
        index = {(round(float(a), 6), round(float(e), 6)): i for i, (a, e) in enumerate(grid)}

        def render(name: str, pose: np.ndarray) -> np.ndarray:
            return grids[name][index[(round(float(pose[0]), 6), round(float(pose[1]), 6))]]

        rng = np.random.default_rng(args.seed + 1000)
        n_cal = 120
        cal_cls = np.arange(n_cal) % len(renderer.class_names)
        cal_poses = np.column_stack([rng.uniform(0, 360, n_cal), rng.uniform(lo, hi, n_cal)])
        cal_imgs = [noisy(renderer.render(renderer.class_names[c], p), args.noise, rng)
                    for c, p in zip(cal_cls, cal_poses, strict=True)]
        for nc in (int(x) for x in args.nc.split(",")):
            t0 = time.perf_counter()
            model = build_model(render, renderer.class_names, space, az, el, extractor="pca", n_components=nc,
                                rng=args.seed, progress=False)
            t_build = time.perf_counter() - t0
            mu_hat = estimate_gibbs_mu(model, cal_imgs, cal_cls)
            mu_ml = estimate_gibbs_mu(model, cal_imgs, cal_cls, cal_poses, method="ml")
            # the scenario pipeline's rule for gibbs_mu: 0 (mean distance of uniform training views to the
            # nearest model view of their class) -- what figures.yaml got before an explicit mu
            probe = GibbsLikelihood(model, 1.0)
            t0 = time.perf_counter()
            d_pipe = [float(np.min(probe.distances_at_views(probe.observe(im))[c]))
                      for c, im in zip(cal_cls, cal_imgs, strict=True)]
            t_view = (time.perf_counter() - t0) / len(cal_imgs)
            mu_pipe = float(np.mean(d_pipe))
            if args.mu:
                mus = [("given", float(x)) for x in args.mu.split(",")]
            else:
                mus = [("pipeline", mu_pipe), ("hat/2", mu_hat / 2), ("hat", mu_hat), ("2hat", 2 * mu_hat)]
            print(f"\n== N_c {nc}: build {t_build:.1f} s, likelihood {1e3 * t_view:.1f} ms per view; calibrated "
                  f"mu_hat {mu_hat:.4g} (Eq. 5 ML: {mu_ml:.4g}, pipeline gibbs_mu 0: {mu_pipe:.4g})")
            for (label, mu), pol in itertools.product(mus, args.policies.split(",")):
                r = run(GibbsLikelihood(model, mu), renderer, space, args.episodes, args.seed, args.t_max, args.noise,
                        args.particles, pol)
                out["results"][f"nc{nc}_mu{mu:.4g}_{pol}"] = dict(r, nc=nc, mu=mu, mu_hat=mu_hat, mu_label=label,
                                                                  policy=pol, build_s=t_build, view_s=t_view)
                print(f"  mu {mu:.4g} ({label}) {pol}: rate t=1..{args.t_max} {r['rate_at_t']}  "
                      f"views {r['mean_views']:.2f}  undecided {r['undecided']}  "
                      f"wrong-first-certain {r['wrong_first_certain']} / {r['episodes']}", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
