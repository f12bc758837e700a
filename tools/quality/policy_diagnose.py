#!/usr/bin/env python3
"""Diagnose the learned viewpoint policy on the cups scenario (issues 4 and 8).

Trains (or loads from the cache) the scenario's experience base, then for a few fixed beliefs (one view
of a cup at a chosen pose) prints, over a grid of moves:

- Q-hat(s, a) of the kernel-Q policy (Eq. 22), the largest kernel weight and the effective number of
  stored pairs behind it, the EKL distance to the nearest stored pair (and that pair's step and Q);
- the "oracle" expected reward of the move: the move simulated ``--sims`` times (hypotheses (class,
  pose) drawn from the belief, the move executed with motion noise, the view rendered by the scenario's
  renderer, fused by a copy of the filter), the reward averaged, split into its class part (entropy of
  the class probabilities) and its pose part (the rest of the belief's differential entropy);
- the class-certainty after the move (what recognition needs).

Also prints summary statistics of the experience base (Q by step, nearest-neighbour EKL distances
among the stored pairs) so that the kernel width D can be set against the distance scale.

Usage: ``.venv/bin/python tools/quality/policy_diagnose.py [--scenario cups] [--sims 24] [--set k=v ...]``
"""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    sys.path.insert(0, str(ROOT / sub))

from avr_nodes.assembly import Pipeline  # noqa: E402
from avr_nodes.core.grid import PoseGrid  # noqa: E402
from avr_nodes.core.rewards import grid_entropy  # noqa: E402
from avr_nodes.core.scenario import Scenario  # noqa: E402
from avr_nodes.core.types import Belief  # noqa: E402


def class_entropy(belief: Belief) -> float:
    p = belief.class_probabilities()
    p = p[p > 0]
    return float(-(p * np.log(p)).sum())


def one_view_belief(pipe: Pipeline, class_index: int, pose: np.ndarray, seed: int) -> Belief:
    env = pipe.make_environment("views", seed, training=True)
    obs = pipe.observation_model()
    filt = pipe.make_filter(seed)
    filt.reset()
    feats = obs.observe(env.reset(class_index, np.asarray(pose, dtype=np.float64)))
    filt.step(None, lambda c, p, _f=feats: obs.log_likelihood(_f, c, p))
    return filt.belief.copy()


def oracle(pipe: Pipeline, belief: Belief, moves: np.ndarray, n_sims: int, seed: int, reward) -> np.ndarray:
    """(n_moves, 4): mean reward, class entropy, pose part, certainty after the move."""
    obs = pipe.observation_model()
    env = pipe.make_environment("views", seed + 2, training=True)  # the scenario's image noise
    s = pipe.scenario
    grid = PoseGrid(belief.space, s.ekl_azimuth_step_deg)
    rng = np.random.default_rng(seed)
    w = belief.weights / belief.weights.sum()
    hyp = rng.choice(belief.size, size=n_sims, p=w)
    out = np.zeros((len(moves), 4))
    filt = pipe.make_filter(seed + 1)
    for i, a in enumerate(moves):
        acc = np.zeros(4)
        for h in hyp:
            c = int(belief.classes[h])
            pose = belief.space.wrap(belief.poses[h] + a + rng.normal(0, s.motion_sigma_deg, size=a.shape))
            feats = obs.observe(env.reset(c, pose))
            filt.set_belief(belief.copy())
            filt.step(np.array(a), lambda cc, pp, _f=feats: obs.log_likelihood(_f, cc, pp))
            b = filt.belief
            hc = class_entropy(b)
            h_all = grid_entropy(b, grid)
            acc += [reward(b, False, np.array(a)), hc, h_all - hc, b.class_probabilities().max()]
        out[i] = acc / n_sims
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="cups")
    ap.add_argument("--sims", type=int, default=24, help="simulated views per move for the oracle")
    ap.add_argument("--step", type=float, default=15.0, help="move grid step (degrees)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--beliefs", default="A1@90,A1@180,A1@270,A1@45",
                    help="comma-separated CLASS@AZIMUTH (2-D: CLASS@AZIMUTH/ELEVATION): the first view of each "
                         "fixed belief; 2-D moves are azimuth moves at elevation move --d-elevation")
    ap.add_argument("--d-elevation", type=float, default=0.0, help="2-D: the elevation part of every move")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    sc = Scenario.load(args.scenario)
    over = {}
    for kv in args.set:
        k, v = kv.split("=", 1)
        over[k] = type(getattr(sc, k))(v) if not isinstance(getattr(sc, k), bool) else v.lower() in ("1", "true")
    if over:
        sc = sc.replace(**over)
    pipe = Pipeline(sc, progress=False)
    exp = pipe.experience()
    policy = pipe.make_policy("rl")
    reward = pipe.reward()
    print(f"scenario {sc.name}: reward {sc.reward}, gamma {sc.gamma}, D {sc.kernel_width_d}, "
          f"prior {sc.q_prior_weight}, bandwidth {policy.bandwidth:.3g}, pairs {exp.size}")
    for t in np.unique(exp.step):
        q = exp.q[exp.step == t]
        print(f"  stored step {t}: n {q.size}, Q mean {q.mean():.3f} sd {q.std():.3f} "
              f"min {q.min():.3f} max {q.max():.3f}")
    # distance scale among the stored states (no shift)
    beliefs = exp.beliefs()[:: max(1, exp.size // 150)]  # a sample of the stored states as queries
    no_shift = np.zeros((exp.size, exp.space.dims))
    nn = []
    allq = []
    for j, st in enumerate(beliefs):
        i = j * max(1, exp.size // 150)
        prof = np.array(policy.query(st, np.random.default_rng(0)).at_shifts(no_shift), dtype=np.float64)
        prof[i] = np.inf
        nn.append(prof.min())
        allq.append(np.sort(prof)[:-1])
    nn = np.array(nn)
    allq = np.concatenate(allq)
    print(f"  EKL to the nearest other stored state (no shift): quantiles 10/50/90 % "
          f"{np.percentile(nn, [10, 50, 90]).round(2).tolist()}; all pairs 1/5/50 %: "
          f"{np.percentile(allq, [1, 5, 50]).round(2).tolist()}")

    az_moves = np.arange(-180.0 + args.step, 180.0 + 1e-9, args.step)
    moves = az_moves[:, None] if sc.dims == 1 else np.column_stack([az_moves, np.full_like(az_moves, args.d_elevation)])
    for spec in args.beliefs.split(","):
        cname, az = spec.split("@")
        ci = pipe.class_names.index(cname)
        pose = np.array([float(x) for x in az.split("/")])
        b = one_view_belief(pipe, ci, pose, seed=11)
        hc = class_entropy(b)
        print(f"\nbelief after one view of {cname} at {az} deg: class probabilities "
              f"{np.round(b.class_probabilities(), 3).tolist()}, H_class {hc:.3f}, "
              f"H_total {grid_entropy(b, PoseGrid(b.space, sc.ekl_azimuth_step_deg)):.3f}")
        diag = policy.explain(b, moves, np.random.default_rng(0))
        dist, qh, wmax, lk = diag.distances, diag.q_hat, diag.max_weight, diag.weights
        neff = lk.sum(axis=1) ** 2 / np.maximum((lk ** 2).sum(axis=1), 1e-300)
        orc = oracle(pipe, b, moves, args.sims, 5, reward)
        chosen = policy.select(b, np.random.default_rng(0))
        print(f"  policy chooses {np.round(chosen, 1).tolist()} deg")
        print("   move   Q-hat  wmax   n_eff  d_near step_near Q_near | oracle_r  H_class  H_pose  certainty")
        for j, a in enumerate(az_moves):
            k = int(np.argmin(dist[j]))
            print(f"  {a:6.0f} {qh[j]:7.3f} {wmax[j]:6.3f} {neff[j]:6.1f} {dist[j, k]:7.2f} {int(exp.step[k]):5d} "
                  f"{exp.q[k]:8.3f} | {orc[j, 0]:8.3f} {orc[j, 1]:7.3f} {orc[j, 2]:7.3f} {orc[j, 3]:8.3f}")
    pipe.close()


if __name__ == "__main__":
    main()
