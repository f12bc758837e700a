"""The one-view ceiling of the figures: how often could any classifier name the class from one image?

For each of ``--views`` random continuous poses (azimuth uniform on the circle, elevation uniform in the
scenario's band), renders the four figures at that pose (the scenario's camera: width, field of view,
radius), adds the scenario's image noise to the true class's render and scores the Bayes classifier that
knows the pose exactly: log p(x | c) = -||x - r_c||^2 / (2 sigma^2) over the four clean renders r_c, ties
(classes whose renders are equal there) shared. It is an upper bound of any one-view rate on these renders:
a recogniser that does not know the pose (the eigenspace, a nearest neighbour) can only do worse. Beside it,
the fraction of poses where each item changes the image (``--visible-grey`` grey levels summed over the
render difference's pixels above it) and, per elevation band, the ceiling's rate.

    python tools/quality/figures_ceiling.py [--views 400] [--width 64] [--fov 30] [--seed 0]

Issue 17 asks one view >= 40 % at N_c = 5; this measures how far that is from what the images allow.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    sys.path.insert(0, str(ROOT / sub))

from tqdm import tqdm  # noqa: E402

from avr_nodes.experiments.intervals import wilson  # noqa: E402
from avr_sim.views import ModelViewRenderer  # noqa: E402


def ceiling(views: int, width: int, fov: float, radius: float, noise: float, band: tuple[float, float],
            seed: int, visible_grey: float, progress: bool) -> dict[str, object]:
    rng = np.random.default_rng(seed)
    az = rng.uniform(0.0, 360.0, views)
    el = rng.uniform(band[0], band[1], views)
    truth = rng.integers(0, 4, views)
    credit = np.zeros(views)
    changed: dict[str, np.ndarray] = {}
    with ModelViewRenderer("figures", width=width, height=width, fov_deg=fov, radius=radius,
                           elevation_range=band) as r:
        names = r.class_names
        renders = np.empty((views, len(names), width * width))
        for i in tqdm(range(views), disable=not progress, desc="views"):
            for k, c in enumerate(names):
                renders[i, k] = r.render(c, [az[i], el[i]]).astype(np.float64).ravel()
    bare = renders[:, names.index("bare")]
    for item in ("quiver", "lamp"):
        diff = np.abs(renders[:, names.index(item)] - bare)
        changed[item] = (diff * (diff > 3.0 * noise)).sum(axis=1) > visible_grey
    for i in range(views):
        x = renders[i, truth[i]] + rng.normal(0.0, noise, width * width)
        logp = -((renders[i] - x) ** 2).sum(axis=1) / (2.0 * noise ** 2)
        best = np.flatnonzero(logp >= logp.max() - 1e-9)
        credit[i] = float(truth[i] in best) / len(best)
    edges = np.linspace(band[0], band[1], 4)
    by_band = {f"{lo:.0f}-{hi:.0f}": float(credit[(el >= lo) & (el < hi + 1e-9)].mean())
               for lo, hi in zip(edges[:-1], edges[1:])}
    return {"rate": float(credit.mean()), "quiver_changes": float(changed["quiver"].mean()),
            "lamp_changes": float(changed["lamp"].mean()),
            "neither": float((~changed["quiver"] & ~changed["lamp"]).mean()), "by_elevation": by_band}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--views", type=int, default=400)
    ap.add_argument("--width", type=int, default=64, help="image side, pixels (figures.yaml: 64)")
    ap.add_argument("--fov", type=float, default=30.0, help="vertical field of view, degrees (figures.yaml: 30)")
    ap.add_argument("--radius", type=float, default=0.40, help="camera distance, m (figures.yaml: 0.40)")
    ap.add_argument("--noise", type=float, default=12.0, help="image noise, grey levels (figures.yaml: 12)")
    ap.add_argument("--band", type=float, nargs=2, default=(10.0, 80.0), help="elevation band, degrees")
    ap.add_argument("--visible-grey", type=float, default=500.0,
                    help="an item changes the image where its render differs by more than this in summed grey levels")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args()
    if a.views < 1 or a.noise <= 0:
        ap.error("--views must be >= 1 and --noise > 0")
    res = ceiling(a.views, a.width, a.fov, a.radius, a.noise, (a.band[0], a.band[1]), a.seed, a.visible_grey,
                  progress=not a.no_progress)
    lo, hi = wilson(int(round(float(res["rate"]) * a.views)), a.views) or (float("nan"), float("nan"))
    print(f"figures one-view ceiling (pose known, {a.views} views, {a.width}px, fov {a.fov:g}, noise {a.noise:g}, "
          f"seed {a.seed}): {100 * res['rate']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] (Wilson 95 %; ties shared, "
          "rounded to whole views)")
    print(f"  the quiver changes the image at {100 * res['quiver_changes']:.1f} % of the poses, the lamp at "
          f"{100 * res['lamp_changes']:.1f} %, neither at {100 * res['neither']:.1f} %")
    by_band = res["by_elevation"]
    assert isinstance(by_band, dict)
    print("  by elevation: " + ", ".join(f"{k} deg {100 * v:.1f} %" for k, v in by_band.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
