"""Benchmark of the recognition core (issue 3); not a test.

Figures (median milliseconds):
- belief_update_ms_m1440: one Condensation step, 1-D: resample + propagate (Eq. 15) + weight with the
  Gaussian likelihood (Eq. 6, N_c = 10, evaluated at the 4 x 360 model views, interpolated per particle)
  + normalise; M = 1440 particles. Goal <= 5.
- belief_update_ms_m6720: the same in 2-D, model views 4 x 72 azimuths x 8 elevations, M = 6720. Goal <= 20.
- pca_features_ms_64: Eq. 1 features (N_c = 10) of one 64x64 uint8 image.
- wavelet_features_ms_128: Eq. 3 features of one 128x128 uint8 image, no shift search.
- wavelet_observe_ms_64_25shifts: Eq. 3 features of the 25 shifted copies of one 64x64 image.
- wavelet_gibbs_ms_clutter64: one Gibbs likelihood evaluation (Eq. 4-5 with the 25-shift search, clipped
  block distances) at every model view of config/clutter.yaml: 10 classes x 80 x 21 views, 64x64 images
  (64 blocks of 8x8).
- gaussian_many_ms_192x1440 / gaussian_loop_ms_192x1440 / gaussian_many_speedup: Eq. 6 at the 4 x 360 model
  views (N_c = 10, full covariance) for 192 observations (the information-gain look-ahead's 12 candidates x
  16 hypotheses): ``log_likelihood_at_views_many`` (one quadratic-form product) against 192 calls of
  ``log_likelihood_at_views``, measured in the same run. The batched product is one BLAS matrix product:
  with BLAS threads on a loaded machine it can lose most of its gain (measured 02:50 under load 5: 110 ms
  with the default 2 threads, 28 ms with ``OPENBLAS_NUM_THREADS=1``, the loop 121-148 ms); the experiment
  workers run single-threaded.

The figures' sizes are those of their names; ``--quick`` (``run(quick=True)``) keeps them and times a few repeats
of each instead of hundreds.

    .venv/bin/python bench/bench_core.py [--quick]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    p = str(ROOT / sub)
    if p not in sys.path:
        sys.path.insert(0, p)

import numpy as np  # noqa: E402

from avr_nodes.core.features import PCAFeatures, WaveletFeatures  # noqa: E402
from avr_nodes.core.fusion import ParticleFilter  # noqa: E402
from avr_nodes.core.likelihood import GaussianLikelihood, GibbsLikelihood  # noqa: E402
from avr_nodes.core.model import ObjectModel  # noqa: E402
from avr_nodes.core.types import PoseSpace  # noqa: E402

CLASSES = ("c0", "c1", "c2", "c3")
N_C = 10
FIGURES = ("belief_update_ms_m1440", "belief_update_ms_m6720", "gaussian_many_ms_192x1440", "gaussian_loop_ms_192x1440",
           "gaussian_many_speedup", "pca_features_ms_64", "wavelet_features_ms_128", "wavelet_observe_ms_64_25shifts",
           "wavelet_gibbs_ms_clutter64")


def _median_ms(fn, repeats: int, warmup: int = 3) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1000.0)


def _synthetic_model(space: PoseSpace, azimuths: np.ndarray, elevations: np.ndarray | None,
                     rng: np.random.Generator) -> ObjectModel:
    view_shape = (azimuths.size,) if elevations is None else (azimuths.size, elevations.size)
    k = len(CLASSES)
    feats = rng.standard_normal((k, *view_shape, N_C))
    a = rng.standard_normal((k, *view_shape, N_C, N_C)) * 0.1
    cov = a @ np.swapaxes(a, -1, -2) + 0.05 * np.eye(N_C)
    return ObjectModel(CLASSES, space, azimuths, elevations, feats, {"type": "pca", "n_components": N_C},
                       {"pca_mean": np.zeros((4, 4)), "pca_components": np.zeros((N_C, 16)),
                        "pca_eigenvalues": np.ones(N_C)},
                       stat_mean=feats, stat_cov=cov, covariance="full")


def _belief_update_ms(space: PoseSpace, m: int, elevations: np.ndarray | None, az_step: float,
                      repeats: int, warmup: int) -> float:
    rng = np.random.default_rng(0)
    model = _synthetic_model(space, np.arange(0.0, 360.0, az_step), elevations, rng)
    lik = GaussianLikelihood(model)
    pf = ParticleFilter(CLASSES, space, m, 1.0, rng=1)
    view = (1, 10) if elevations is None else (1, 10, 3)  # class 1 at one model view: one feature vector (N_C,)
    obs = model.stat_mean[view] + 0.1 * rng.standard_normal(N_C)
    action = np.array([10.0] if space.dims == 1 else [10.0, 0.0])

    def step() -> None:
        pf.predict(action)
        pf.update(lik.log_likelihood(obs, pf.classes, pf.poses))
        if pf.effective_sample_size() < 10:  # keep the benchmark in a steady state
            pf.reset()

    return _median_ms(step, repeats, warmup)


def run(quick: bool = False) -> dict[str, float]:
    """Every figure; ``quick``: the same sizes, 1-3 repeats each."""

    def reps(n: int) -> int:
        return min(n, 3) if quick else n

    warm = 1 if quick else 3
    rng = np.random.default_rng(0)
    out: dict[str, float] = {}
    out["belief_update_ms_m1440"] = _belief_update_ms(PoseSpace(1), 1440, None, 1.0, reps(200), warm)
    out["belief_update_ms_m6720"] = _belief_update_ms(PoseSpace(2), 6720, np.arange(10.0, 81.0, 10.0), 5.0,
                                                      reps(100), warm)
    gl = GaussianLikelihood(_synthetic_model(PoseSpace(1), np.arange(0.0, 360.0, 1.0), None, rng))
    many = gl.mean[rng.integers(0, gl.mean.shape[0], 192)] + 0.1 * rng.standard_normal((192, N_C))
    out["gaussian_many_ms_192x1440"] = _median_ms(lambda: gl.log_likelihood_at_views_many(many), reps(20), warm)
    out["gaussian_loop_ms_192x1440"] = _median_ms(lambda: [gl.log_likelihood_at_views(o) for o in many], reps(5),
                                                  warmup=1)
    out["gaussian_many_speedup"] = out["gaussian_loop_ms_192x1440"] / out["gaussian_many_ms_192x1440"]
    imgs = (rng.uniform(size=(200, 64, 64)) * 255).astype(np.uint8)
    pca = PCAFeatures().fit(imgs, N_C)
    img64 = imgs[5]
    out["pca_features_ms_64"] = _median_ms(lambda: pca.extract(img64), reps(500), warm)
    wf = WaveletFeatures()
    img128 = (rng.uniform(size=(128, 128)) * 255).astype(np.uint8)
    out["wavelet_features_ms_128"] = _median_ms(lambda: wf.extract(img128), reps(500), warm)
    shifts = [(dy * 2, dx * 2) for dy in range(-2, 3) for dx in range(-2, 3)]
    ws = WaveletFeatures(shifts=shifts)
    out["wavelet_observe_ms_64_25shifts"] = _median_ms(lambda: ws.observe(img64), reps(50), warm)
    az, el = np.arange(80) * 4.5, 10.0 + np.arange(21) * 3.5
    feats = rng.normal(size=(10, az.size, el.size, 64, 2))
    model = ObjectModel(tuple(f"o{i}" for i in range(10)), PoseSpace(2), az, el, feats, ws.config())
    lik = GibbsLikelihood(model, 0.05)
    obs = ws.observe(img64)
    out["wavelet_gibbs_ms_clutter64"] = _median_ms(lambda: lik.log_likelihood_at_views(obs), reps(5), warmup=1)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a few repeats of each figure (the CI smoke)")
    for key, value in run(ap.parse_args(argv).quick).items():
        print(f"{key:34s} {value:10.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
