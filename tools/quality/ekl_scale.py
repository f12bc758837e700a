#!/usr/bin/env python3
"""The scale of the EKL state distance on real cups beliefs (issue 17).

Loads (or trains) the scenario's experience base and prints:

1. the particle sets' mean minimal distance (Eq. 17's window by Ref. 5, taken from the particle set);
2. fast (grid + FFT) against faithful (Parzen + Monte Carlo, Eq. 30) EKL on random pairs of stored states,
   with their ratios, for several windows; and the fast EKL under lower density floors (the cap);
3. for first-view stored states as queries, over every grid move: the kernel weight share the certain stored
   states (max class probability > 0.9) carry and the effective number of pairs, for D = 2, 10, 50 and
   several windows / floors / distance scales (why wide D washes Q-hat out).

Usage: ``AVR_CACHE_DIR=... .venv/bin/python tools/quality/ekl_scale.py [--pairs 12] [--queries 12]``
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    sys.path.insert(0, str(ROOT / sub))

from avr_nodes.assembly import Pipeline  # noqa: E402
from avr_nodes.core.ekl import FaithfulEKL, FastEKL  # noqa: E402
from avr_nodes.core.policy import KernelQConfig, KernelQPolicy  # noqa: E402
from avr_nodes.core.scenario import Scenario  # noqa: E402


def mean_minimal_distance(poses: np.ndarray, classes: np.ndarray) -> float:
    """Mean over particles of the azimuth distance to the nearest other particle of the same class."""
    out = []
    for k in np.unique(classes):
        p = np.sort(poses[classes == k, 0])
        if p.size < 2:
            continue
        gaps = np.diff(np.concatenate([p, [p[0] + 360.0]]))
        out.append(np.minimum(gaps, np.roll(gaps, 1)))
    return float(np.concatenate(out).mean()) if out else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pairs", type=int, default=12)
    ap.add_argument("--queries", type=int, default=12)
    args = ap.parse_args()
    pipe = Pipeline(Scenario.load("cups"), progress=False)
    exp = pipe.experience()
    bel = exp.beliefs()
    mmd = [mean_minimal_distance(b.poses, b.classes) for b in bel]
    print(f"stored pairs {exp.size}, M {bel[0].size}; mean minimal particle distance (degrees) 10/50/90 %: "
          f"{np.round(np.nanpercentile(mmd, [10, 50, 90]), 4).tolist()}")
    rng = np.random.default_rng(0)
    idx = rng.choice(exp.size, size=(args.pairs, 2))
    for window in (30.0, 3.0, 1.0):
        fast = FastEKL(exp.space, window, single_precision=False)
        faithful = FaithfulEKL(exp.space, window, n_mc=512)
        d = np.array([(fast.distance(bel[i], bel[j]), faithful.distance(bel[i], bel[j], np.random.default_rng(1)))
                      for i, j in idx])
        ratio = d[:, 0] / np.maximum(d[:, 1], 1e-9)
        print(f"window {window:4.0f}: fast {d[:, 0].round(1).tolist()}\n              faithful {d[:, 1].round(1).tolist()}"
              f"\n              ratio min {ratio.min():.3f} max {ratio.max():.3f}")
        for floor in (1e-30, 1e-200):
            low = FastEKL(exp.space, window, floor_ratio=floor, single_precision=False)
            print(f"              floor {floor:g}: fast {[round(low.distance(bel[i], bel[j]), 1) for i, j in idx]}")
    cert = np.array([b.class_probabilities().max() for b in bel])
    print(f"certain stored states (max p > 0.9): {cert.__gt__(0.9).mean():.2f}; by step "
          f"{[round(float((cert[exp.step == t] > 0.9).mean()), 2) for t in np.unique(exp.step)]}")
    queries = [i for i in range(exp.size) if exp.step[i] == 0][: args.queries]
    for window, floor, scale in ((30.0, 1e-4, 1.0), (30.0, 1e-4, 10.0), (30.0, 1e-30, 1.0), (5.0, 1e-300, 1.0)):
        pol = KernelQPolicy(exp, KernelQConfig(kernel_width=1.0, bandwidth=window, floor_ratio=floor))
        rows = {dd: [] for dd in (2.0, 10.0, 50.0)}
        for i in queries:
            dist = pol.explain(bel[i]).distances.astype(np.float64) * scale
            dist[:, i] = np.inf  # not the query itself
            for dd, acc in rows.items():
                lw = -(dist / dd) ** 2
                w = np.exp(lw - lw.max(axis=1, keepdims=True))
                w /= w.sum(axis=1, keepdims=True)
                acc.append(((w * (cert > 0.9)[None]).sum(axis=1).mean(), (1.0 / (w ** 2).sum(axis=1)).mean()))
        print(f"window {window:g}, floor {floor:g}, distance scale {scale:g}:")
        for dd, acc in rows.items():
            a = np.array(acc)
            print(f"   D {dd:4.0f}: weight share of certain stored states {a[:, 0].mean():.2f}, "
                  f"effective pairs {a[:, 1].mean():6.1f}")


if __name__ == "__main__":
    main()
