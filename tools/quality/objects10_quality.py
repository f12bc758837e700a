"""Recognition quality of the Gibbs likelihood (Eq. 5) with wavelet features (Eq. 3-4, 25-shift search) on
the simulator's `objects10` set: model from the uniform background, evaluation on uniform, mild and heavy.

Builds a 2-D model (``--size`` px, grid ``--az-step`` x ``--el-step``) for every Eq. 4 variant
(``paper``: per-block floor 1e-12, no cap, Eq. 4 as printed; ``floor``: floor 0.05, no cap, the previous
fix; ``clipped``: the current ``WaveletFeatures`` defaults, blocks clipped to [0.05, 0.5]). Per variant it
picks mu three ways:

- ``uniform``: ``estimate_gibbs_mu`` on off-grid uniform-background views (with the object shift);
- ``ml``: the scenario pipeline's ``gibbs_mu: 0`` rule (mean distance of uniform views to their class);
- ``heldout``: ``estimate_gibbs_mu`` on off-grid views of uniform, mild and heavy backgrounds rendered with
  another clutter layout (``--heldout-seed``) than the evaluation views (``--seed``): the model stays
  uniform-only, the clutter the evaluation meets is never seen;
- ``clutter``: the same on the held-out mild and heavy views only.

Per background it prints the one-view rate, the true class's mean posterior and the number of views
certain (>= 0.9) of a wrong object, and (``--episodes`` > 0) random-move episodes with the particle filter
(M = ``--particles``, T_max = ``--t-max``): rate at t = 1..T_max, mean views to certainty, wrong first
certain. Evaluation views and episodes are the same for every variant.

    python tools/quality/objects10_quality.py [--size 64] [--views 60] [--episodes 20] [--json out.json]

``--scenario clutter [--set key=value ...]`` calibrates mu for the scenario pipeline instead: it builds (or
loads) the pipeline's own model in ``AVR_CACHE_DIR`` (so the experiment reuses it), renders labelled views
at random poses on uniform, mild and heavy backgrounds with the scenario's object shift and clutter layouts
``--cal-layouts`` (never the layout the pipeline evaluates on: refused), and prints ``estimate_gibbs_mu``
on all of them (one mu for every background: the system does not know which it meets), on the uniform ones
only and on the cluttered ones only, then the one-view rate and the views certain of a wrong object per
background on check views of yet another layout (``--check-layout``), and (``--episodes``) random-move
episodes there:

    AVR_CACHE_DIR=... python tools/quality/objects10_quality.py --scenario clutter --views 60 --episodes 20
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.special import logsumexp

ROOT = Path(__file__).resolve().parents[2]
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    sys.path.insert(0, str(ROOT / sub))

from model_grid import model_grid  # noqa: E402

from avr_nodes.core.episode import RenderEnvironment, run_episode  # noqa: E402
from avr_nodes.core.features import WaveletFeatures  # noqa: E402
from avr_nodes.core.fusion import ParticleFilter  # noqa: E402
from avr_nodes.core.likelihood import GibbsLikelihood, estimate_gibbs_mu  # noqa: E402
from avr_nodes.core.model_build import build_model  # noqa: E402
from avr_nodes.core.policy import RandomPolicy  # noqa: E402
from avr_nodes.core.scenario import BACKGROUNDS  # noqa: E402
from avr_nodes.core.termination import Termination  # noqa: E402
from avr_nodes.core.types import PoseSpace  # noqa: E402
from avr_nodes.experiments import quality_summary, record_from_result  # noqa: E402

VARIANTS = {"paper": {"distance_floor": 1e-12, "distance_cap": None},
            "floor": {"distance_floor": 0.05, "distance_cap": None},
            "clipped": {}}  # the WaveletFeatures defaults
THRESHOLD = 0.9


def one_view(lik: GibbsLikelihood, feats: list[np.ndarray], cls: np.ndarray, mu: float) -> dict[str, float]:
    k = lik.model.n_classes
    dist = np.stack([lik.distances_at_views(f).reshape(k, -1) for f in feats])
    per_class = logsumexp(-dist / mu, axis=2)
    post = np.exp(per_class - logsumexp(per_class, axis=1, keepdims=True))
    top = post.argmax(axis=1)
    return {"rate": float(np.mean(top == cls)), "true_prob": float(np.mean(post[np.arange(cls.size), cls])),
            "wrong_certain": int(np.sum((post.max(axis=1) >= THRESHOLD) & (top != cls))),
            "right_certain": int(np.sum((post.max(axis=1) >= THRESHOLD) & (top == cls)))}



def one_view_row(lik: Any, feats: dict[str, list], labels: dict[str, Any], label: str, mu: float, n_views: int,
                 width: int) -> dict[str, Any]:
    """``one_view`` on every background for one mu, printed as one line: {"mu": mu, background: result}."""
    row: dict[str, Any] = {"mu": mu}
    line = f"  mu {label:{width}s} {mu:8.4g}:"
    for bg in BACKGROUNDS:
        r = one_view(lik, feats[bg], labels[bg], mu)
        row[bg] = r
        line += (f" | {bg} rate {r['rate']:.2f} p_true {r['true_prob']:.2f} wrong>=.9 "
                 f"{r['wrong_certain']:2d} right>=.9 {r['right_certain']:2d}")
    print(line + f"  (of {n_views})", flush=True)
    return row


def episode_rows(lik: Any, renders: dict[str, Any], names: Any, space: Any, n_episodes: int, seed: int, t_max: int,
                 n_particles: int) -> dict[str, Any]:
    """``episodes`` (random moves) on every background, printed: {"<background>_episodes": result}."""
    out: dict[str, Any] = {}
    for bg in BACKGROUNDS:
        e = episodes(lik, renders[bg], names, space, n_episodes, seed, t_max, n_particles)
        out[f"{bg}_episodes"] = e
        print(f"      {bg:7s} random moves: rate t=1..{t_max} {e['rate_at_t']}  views "
              f"{e['mean_views']:.2f}  undecided {e['undecided']}  wrong-first-certain "
              f"{e['wrong_first_certain']} / {e['episodes']}", flush=True)
    return out


def episodes(lik: GibbsLikelihood, render: Any, names: tuple[str, ...], space: PoseSpace, n: int, seed: int,
             t_max: int, particles: int) -> dict[str, Any]:
    records = []
    for e, child in enumerate(np.random.SeedSequence(seed).spawn(n)):
        r_env, r_pf, r_pol, r_start = (np.random.default_rng(s) for s in child.spawn(4))
        env = RenderEnvironment(render, names, space, motion_sigma=1.0, rng=r_env)
        pf = ParticleFilter(names, space, particles, motion_sigma=1.0, rng=r_pf)
        cls = e % len(names)
        lo, hi = space.elevation_range
        start = np.array([r_start.uniform(0, 360), r_start.uniform(lo, hi)])
        res = run_episode(env, lik, pf, RandomPolicy(), Termination(THRESHOLD, t_max, len(names)), cls, start,
                          r_pol, run_to_t_max=True)
        records.append(record_from_result(res, e, t_max))
    return quality_summary(records, THRESHOLD)


def _set_value(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"--set takes key=value (a scenario parameter), got {text!r}")
    try:
        parsed: Any = json.loads(value)
    except json.JSONDecodeError:
        parsed = value
    return key, parsed


def calibrate_scenario(args: argparse.Namespace) -> dict[str, Any]:
    """mu for the scenario pipeline (its model, renderer settings, object shift), from views of clutter layouts
    the pipeline's evaluation never shows; checked on views of another layout (see the module docstring)."""
    from avr_nodes.assembly import Pipeline
    from avr_nodes.core.cache import default_cache_dir
    from avr_nodes.core.scenario import Scenario
    from avr_sim.views import ModelViewRenderer

    base = Scenario.load(args.scenario)
    # from_params: ints given for float parameters become floats, so the model cache key is the experiment's
    sc = Scenario.from_params({**base.to_params(), **dict(args.set or [])}, name=base.name)
    cache = os.environ.get("AVR_CACHE_DIR") or str(default_cache_dir())
    pipe = Pipeline(sc, cache_dir=cache, progress=True)
    out: dict[str, Any] = {"scenario": args.scenario, "overrides": dict(args.set or []), "results": {}}
    renderers: list[Any] = []
    try:
        t0 = time.perf_counter()
        model = pipe.model()
        names = tuple(model.class_names)
        out["model"] = {"views": int(model.n_views), "grid_deg": [sc.model_azimuth_step_deg,
                                                                  sc.model_elevation_step_deg],
                        "build_or_load_s": time.perf_counter() - t0}
        print(f"model: {model.n_views} views x {len(names)} classes (grid {sc.model_azimuth_step_deg} x "
              f"{sc.model_elevation_step_deg} deg), built or loaded in {time.perf_counter() - t0:.1f} s")
        eval_layout = pipe.renderer(sc.background, sc.object_shift_px).background_seed
        cal_layouts = [int(v) for v in args.cal_layouts.split(",") if v]
        if eval_layout in cal_layouts or args.check_layout == eval_layout:
            raise SystemExit(f"--cal-layouts {cal_layouts} / --check-layout {args.check_layout} must not contain "
                             f"the clutter layout the pipeline evaluates on ({eval_layout})")
        space = sc.space
        lo, hi = space.elevation_range
        rng = np.random.default_rng([args.seed, 31])

        def make(bg: str, layout: int) -> Any:
            r = ModelViewRenderer(sc.object_set, width=sc.image_width, height=sc.image_height, fov_deg=sc.fov_deg,
                                  radius=sc.radius, background=bg, cache_dir=pipe.cache_dir,
                                  fixed_elevation=sc.fixed_elevation_deg,
                                  elevation_range=(sc.elevation_min_deg, sc.elevation_max_deg),
                                  object_shift_px=sc.object_shift_px, seed=1000 + layout, background_seed=layout)
            renderers.append(r)
            return r

        def sample(r: Any, n: int) -> tuple[np.ndarray, list[np.ndarray]]:
            cls = np.arange(n) % len(names)
            poses = np.column_stack([rng.uniform(0, 360, n), rng.uniform(lo, hi, n)])
            return cls, [r.render(names[c], p) for c, p in zip(cls, poses, strict=True)]

        t0 = time.perf_counter()
        cal = {bg: [sample(make(bg, lay), args.views) for lay in cal_layouts] for bg in BACKGROUNDS}
        checks = {bg: make(bg, args.check_layout) for bg in BACKGROUNDS}
        check_views = {bg: sample(r, args.views) for bg, r in checks.items()}
        print(f"calibration views ({args.views} per background and layout {cal_layouts}) and check views "
              f"(layout {args.check_layout}) rendered in {time.perf_counter() - t0:.1f} s")

        def pool(bgs: tuple[str, ...]) -> tuple[list[np.ndarray], np.ndarray]:
            parts = [part for bg in bgs for part in cal[bg]]
            return [im for _, ims in parts for im in ims], np.concatenate([c for c, _ in parts])

        t0 = time.perf_counter()
        mus = {"all": estimate_gibbs_mu(model, *pool(BACKGROUNDS)), "uniform": estimate_gibbs_mu(model, *pool(
            ("uniform",))), "clutter": estimate_gibbs_mu(model, *pool(("mild", "heavy")))}
        t_cal = time.perf_counter() - t0
        mus["2 x all"] = 2.0 * mus["all"]
        mus.update({f"given {v}": float(v) for v in args.mu.split(",") if v})
        lik = GibbsLikelihood(model, 1.0)
        feats = {bg: [lik.observe(im) for im in ims] for bg, (_, ims) in check_views.items()}
        t0 = time.perf_counter()
        lik.log_likelihood_at_views(feats["mild"][0])
        t_view = time.perf_counter() - t0
        print(f"mu (calibrated, {t_cal:.1f} s): " + ", ".join(f"{k} {v:.4g}" for k, v in mus.items())
              + f"; likelihood at every model view {1e3 * t_view:.0f} ms per view")
        out.update(eval_layout=eval_layout, cal_layouts=cal_layouts, check_layout=args.check_layout,
                   views=args.views, likelihood_s=t_view)
        for label, mu in mus.items():
            row = one_view_row(lik, feats, {bg: check_views[bg][0] for bg in BACKGROUNDS}, label, mu, args.views, 10)
            if args.episodes > 0 and label in args.episode_mus.split(","):
                row.update(episode_rows(GibbsLikelihood(model, mu), {bg: checks[bg].render for bg in BACKGROUNDS},
                                        names, space, args.episodes, args.seed + 100, sc.t_max, sc.n_particles))
            out["results"][label] = row
    finally:
        for r in renderers:
            r.close()
        pipe.close()
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="", help="calibrate mu for this scenario's pipeline (e.g. clutter)")
    ap.add_argument("--set", type=_set_value, action="append", help="--scenario: scenario override key=value")
    ap.add_argument("--cal-layouts", default="1,2", help="--scenario: clutter layouts of the calibration views")
    ap.add_argument("--check-layout", type=int, default=3, help="--scenario: clutter layout of the check views")
    ap.add_argument("--episode-mus", default="all,2 x all", help="--scenario: mu labels to run episodes with")
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--az-step", type=float, default=10.0)
    ap.add_argument("--el-step", type=float, default=10.0)
    ap.add_argument("--shift-step", type=int, default=2, help="shift search offsets {-2..2} x step px "
                    "(config/clutter.yaml wavelet_shift_step_px: 2)")
    ap.add_argument("--views", type=int, default=60, help="one-view evaluation views per background")
    ap.add_argument("--episodes", type=int, default=0, help="random-move episodes per background and variant")
    ap.add_argument("--t-max", type=int, default=6)
    ap.add_argument("--particles", type=int, default=1200)
    ap.add_argument("--seed", type=int, default=1, help="evaluation clutter layout and views")
    ap.add_argument("--heldout-seed", type=int, default=2, help="clutter layout of the mu calibration views")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--mu-rules", default="uniform,ml,heldout,clutter", help="comma-separated mu rules")
    ap.add_argument("--mu", default="", help="comma-separated fixed mu values to run as well")
    ap.add_argument("--object-shift", type=float, default=8.0, help="object_shift_px of the evaluation views "
                    "(config/clutter.yaml: 8)")
    ap.add_argument("--cache", default="/tmp/avr_quality_cache")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    if args.scenario:
        return calibrate_scenario(args)
    from avr_sim.views import ModelViewRenderer

    space = PoseSpace(2)
    lo, hi = space.elevation_range
    az, el, grid = model_grid(space, args.az_step, args.el_step)
    shifts = [(dy * args.shift_step, dx * args.shift_step) for dy in range(-2, 3) for dx in range(-2, 3)]
    out: dict[str, Any] = {"size": args.size, "grid": [args.az_step, args.el_step], "shift_step": args.shift_step,
                           "results": {}}
    rng = np.random.default_rng(args.seed)
    renderers = {}
    try:
        uni = ModelViewRenderer("objects10", args.size, args.size, cache_dir=args.cache)
        renderers["model"] = uni
        names = uni.class_names
        t0 = time.perf_counter()
        grids = {n: uni.render_grid(n, grid) for n in names}
        print(f"model views: {grid.shape[0]} x {len(names)} classes rendered or loaded in "
              f"{time.perf_counter() - t0:.1f} s")
        index = {(round(float(a), 6), round(float(e), 6)): i for i, (a, e) in enumerate(grid)}

        def model_view(n: str, p: np.ndarray) -> np.ndarray:
            return grids[n][index[(round(float(p[0]), 6), round(float(p[1]), 6))]]

        for bg in BACKGROUNDS:
            for kind, bseed in (("eval", args.seed), ("heldout", args.heldout_seed)):
                renderers[f"{kind}_{bg}"] = ModelViewRenderer(
                    "objects10", args.size, args.size, cache_dir=args.cache, background=bg, background_seed=bseed,
                    object_shift_px=args.object_shift, seed=bseed)

        def sample(kind: str, bg: str, n: int) -> tuple[np.ndarray, list[np.ndarray]]:
            cls = np.arange(n) % len(names)
            poses = np.column_stack([rng.uniform(0, 360, n), rng.uniform(lo, hi, n)])
            r = renderers[f"{kind}_{bg}"]
            return cls, [r.render(names[c], p) for c, p in zip(cls, poses, strict=True)]

        t0 = time.perf_counter()
        evals = {bg: sample("eval", bg, args.views) for bg in BACKGROUNDS}
        cal_u = sample("heldout", "uniform", 60)
        cal_mix = [sample("heldout", bg, 40) for bg in BACKGROUNDS]
        cal_mix_cls = np.concatenate([c for c, _ in cal_mix])
        cal_mix_imgs = [im for _, ims in cal_mix for im in ims]
        print(f"evaluation and calibration views rendered in {time.perf_counter() - t0:.1f} s")
        for variant in args.variants.split(","):
            ext = WaveletFeatures(shifts=shifts, **VARIANTS[variant])
            t0 = time.perf_counter()
            model = build_model(model_view, names, space, az, el, extractor=ext, progress=False)
            t_build = time.perf_counter() - t0
            lik = GibbsLikelihood(model, 1.0)
            t0 = time.perf_counter()
            feats = {bg: [lik.observe(im) for im in imgs] for bg, (_, imgs) in evals.items()}
            t_obs = (time.perf_counter() - t0) / sum(len(f) for f in feats.values())
            lik.distances_at_views(feats["mild"][0])  # warm-up
            t0 = time.perf_counter()
            lik.log_likelihood_at_views(feats["mild"][1])
            t_view = time.perf_counter() - t0
            d_ml = [float(np.min(lik.distances_at_views(lik.observe(im))[c]))
                    for c, im in zip(cal_u[0], cal_u[1], strict=True)]
            n_u = len(cal_mix[0][1])  # the mixture's uniform views come first
            mus = {"uniform": estimate_gibbs_mu(model, cal_u[1], cal_u[0]), "ml": float(np.mean(d_ml)),
                   "heldout": estimate_gibbs_mu(model, cal_mix_imgs, cal_mix_cls),
                   "clutter": estimate_gibbs_mu(model, cal_mix_imgs[n_u:], cal_mix_cls[n_u:])}
            mus = {k: v for k, v in mus.items() if k in args.mu_rules.split(",")}
            mus.update({f"given{i}": float(v) for i, v in enumerate(args.mu.split(",")) if v})
            print(f"\n== {variant} {VARIANTS[variant] or '(defaults)'}: model build {t_build:.2f} s, features "
                  f"{1e3 * t_obs:.1f} ms + likelihood {1e3 * t_view:.0f} ms per view ({model.n_views} views x {len(names)} classes, {len(shifts)} "
                  f"shifts); mu " + ", ".join(f"{k} {v:.4g}" for k, v in mus.items()))
            for label, mu in mus.items():
                row = one_view_row(lik, feats, {bg: evals[bg][0] for bg in BACKGROUNDS}, label, mu, args.views, 8)
                if args.episodes > 0 and label != "ml":
                    row.update(episode_rows(GibbsLikelihood(model, mu),
                                            {bg: renderers[f"eval_{bg}"].render for bg in BACKGROUNDS}, names, space,
                                            args.episodes, args.seed + 100, args.t_max, args.particles))
                out["results"][f"{variant}_{label}"] = dict(row, build_s=t_build, view_s=t_view, observe_s=t_obs)
    finally:
        for r in renderers.values():
            r.close()
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
