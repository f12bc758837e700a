"""One-view quality of the Gibbs likelihood (Eq. 5) with wavelet features (Eq. 3-4, 25-shift search) on
the simulator's `objects10` set: model from the uniform background, evaluation on uniform, mild and heavy.

Builds a 2-D model (``--size`` px, grid ``--az-step`` x ``--el-step``), calibrates mu on off-grid
uniform-background views (``core.likelihood.estimate_gibbs_mu``), then prints per background the
one-view recognition rate and the true class's mean posterior, with mu calibrated on uniform views
and with mu calibrated on that background's own views.

    python tools/quality/objects10_quality.py [--size 64] [--views 40]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.special import logsumexp

ROOT = Path(__file__).resolve().parents[2]
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    sys.path.insert(0, str(ROOT / sub))

from avr_nodes.core.features import WaveletFeatures  # noqa: E402
from avr_nodes.core.likelihood import GibbsLikelihood, estimate_gibbs_mu  # noqa: E402
from avr_nodes.core.model import build_model  # noqa: E402
from avr_nodes.core.types import PoseSpace  # noqa: E402


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--az-step", type=float, default=10.0)
    ap.add_argument("--el-step", type=float, default=17.5)
    ap.add_argument("--views", type=int, default=40, help="evaluation views per background")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--floor", type=float, default=0.05, help="WaveletFeatures distance_floor (1e-12: Eq. 4 as is)")
    ap.add_argument("--object-shift", type=float, default=8.0, help="object_shift_px of the evaluation views "
                    "(config/clutter.yaml: 8)")
    ap.add_argument("--cache", default="/tmp/avr_quality_cache")
    args = ap.parse_args(argv)
    from avr_sim.views import ModelViewRenderer

    space = PoseSpace(2)
    lo, hi = space.elevation_range
    az = np.arange(0.0, 360.0, args.az_step)
    el = np.arange(lo, hi + 1e-9, args.el_step)
    a2, e2 = np.meshgrid(az, el, indexing="ij")
    grid = np.column_stack([a2.ravel(), e2.ravel()])
    step = args.size // 16  # the paper's {-16, -8, 0, 8, 16} at 128 px, scaled
    shifts = [(dy * step, dx * step) for dy in (-2, -1, 0, 1, 2) for dx in (-2, -1, 0, 1, 2)]
    out: dict[str, Any] = {}
    with ModelViewRenderer("objects10", args.size, args.size, cache_dir=args.cache) as uni:
        t0 = time.perf_counter()
        grids = {n: uni.render_grid(n, grid) for n in uni.class_names}
        index = {(round(float(a), 6), round(float(e), 6)): i for i, (a, e) in enumerate(grid)}
        model = build_model(lambda n, p: grids[n][index[(round(float(p[0]), 6), round(float(p[1]), 6))]],
                            uni.class_names, space, az, el, extractor=WaveletFeatures(shifts=shifts, distance_floor=args.floor), progress=False)
        print(f"model: {grid.shape[0]} views x {len(uni.class_names)} classes in {time.perf_counter() - t0:.1f} s")
        names = uni.class_names
        rng = np.random.default_rng(args.seed)
        cal_cls = np.arange(60) % len(names)
        cal_poses = np.column_stack([rng.uniform(0, 360, cal_cls.size), rng.uniform(lo, hi, cal_cls.size)])
        cal = [uni.render(names[c], p) for c, p in zip(cal_cls, cal_poses, strict=True)]
        mu_hat = estimate_gibbs_mu(model, cal, cal_cls)
        print(f"calibrated mu_hat {mu_hat:.4g} (distance floor {args.floor:g})")
    for background in ("uniform", "mild", "heavy"):
        with ModelViewRenderer("objects10", args.size, args.size, cache_dir=args.cache, background=background,
                               background_seed=args.seed, object_shift_px=args.object_shift) as r:
            cls = rng.integers(len(names), size=args.views)
            poses = np.column_stack([rng.uniform(0, 360, args.views), rng.uniform(lo, hi, args.views)])
            imgs = [r.render(names[c], p) for c, p in zip(cls, poses, strict=True)]
            bg_cal = [r.render(names[c], p) for c, p in zip(cal_cls, cal_poses, strict=True)]
        mu_bg = estimate_gibbs_mu(model, bg_cal, cal_cls)  # calibrated on this background's own views
        lik = GibbsLikelihood(model, 1.0)
        dist = np.stack([lik.distances_at_views(lik.observe(im)).reshape(len(names), -1) for im in imgs])
        for label, mu in (("uniform-calibrated", mu_hat), (f"{background}-calibrated", mu_bg)):
            per_class = logsumexp(-dist / mu, axis=2)
            post = np.exp(per_class - logsumexp(per_class, axis=1, keepdims=True))
            rate = float(np.mean(post.argmax(axis=1) == cls))
            true_p = float(np.mean(post[np.arange(cls.size), cls]))
            wrong_certain = int(np.sum((post.max(axis=1) >= 0.9) & (post.argmax(axis=1) != cls)))
            out[f"{background}_{label}"] = {"mu": mu, "rate": rate, "true_prob": true_p, "wrong_certain": wrong_certain}
            print(f"  {background:7s} mu {mu:.4g} ({label}): one-view rate {rate:.3f}  true-class prob {true_p:.3f}  "
                  f"wrong certain (>= 0.9) {wrong_certain} / {cls.size}")
    return out


if __name__ == "__main__":
    main()
