#!/usr/bin/env python3
"""The cost experiment as a front (issue 29): a lambda sweep of the policies that price motion, one
plot of the rate at T_max against the travel, one curve a policy, each point with its paired
interval against a reference policy.

For every lambda (``--lambdas``, at least 4) it runs ``experiment`` (``tools/ros2_run.py avr_nodes
experiment``, a process of its own) with ``--set travel_cost_per_rad=<lambda>`` into
``<out>/lambda_<lambda>``; a lambda whose directory already holds a ``summary.json`` is read, not
run again (``--plot-only``: run nothing). Then, from each run's ``episodes.jsonl``
(``experiments.provenance.read_episodes``), per policy and lambda:

- the rate at T_max (share of episodes whose top class is right after T_max views) with its Wilson
  interval, the mean travel (rad) and mean duration (s) of the moves until the decision (the first
  view at the certainty threshold; undecided: every move), the mean views to the decision and the
  mean wall time of an episode (rendering, fusion and planning: what planning costs on top of the
  motion);
- against the reference policy at the same lambda (``--reference``, default ``info_gain_cost``),
  over the episodes both ran (the experiment's common random numbers): the paired differences of the
  rate at T_max, the travel and the duration with their 95 % paired bootstrap intervals
  (``experiments.intervals``), and the travel ratio.

Written to ``<out>``: ``front.json`` (every number above, per lambda and policy), ``front.md`` (the
table) and ``front.png``: rate at T_max (y) against the mean travel (x), one curve a policy through
its lambdas; the reference's points carry their Wilson interval (y), every other point the paired
intervals of its differences to the reference at that lambda (the bars span point + [low, high] -
difference on each axis).

    .venv/bin/python tools/cost_front.py --scenario figures_cost --lambdas 0.02,0.05,0.1,0.2 \\
        --policies info_gain_cost,lookahead --episodes-per-class 100 --out DIR [--seed 1] \\
        [--workers 2] [--train-seeds 0,1,2] [--seed-role held-out] [--set KEY=VALUE ...] \\
        [--plot-only]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    if str(ROOT / sub) not in sys.path:
        sys.path.insert(0, str(ROOT / sub))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from avr_nodes.core.policy import POLICY_NAMES  # noqa: E402
from avr_nodes.core.scenario import Scenario, parse_set_items  # noqa: E402
from avr_nodes.experiments.intervals import (  # noqa: E402
    compare_settings,
    paired_difference,
    wilson,
)
from avr_nodes.experiments.provenance import EPISODES_FILE, read_episodes  # noqa: E402
from avr_nodes.experiments.records import EpisodeRecord  # noqa: E402
from avr_nodes.experiments.statistics import views_to_decision  # noqa: E402

MIN_LAMBDAS = 4


def _lambda_dir(out: Path, lam: float) -> Path:
    return out / f"lambda_{lam:g}"


def experiment_command(ns: argparse.Namespace, lam: float) -> list[str]:
    """The ``experiment`` command of one lambda."""
    cmd = [
        sys.executable,
        str(ROOT / "tools" / "ros2_run.py"),
        "avr_nodes",
        "experiment",
        "--scenario",
        ns.scenario,
        "--policies",
        ",".join(ns.policies),
        "--episodes-per-class",
        str(ns.episodes_per_class),
        "--seed",
        str(ns.seed),
        "--workers",
        str(ns.workers),
        "--out",
        str(_lambda_dir(ns.out, lam)),
        "--set",
        f"travel_cost_per_rad={lam:g}",
        "--no-progress",
    ]
    if ns.train_seeds:
        cmd += ["--train-seeds", ns.train_seeds]
    if ns.seed_role:
        cmd += ["--seed-role", ns.seed_role]
    for item in ns.set:
        cmd += ["--set", item]
    return cmd


def _to_decision(rec: EpisodeRecord, values: np.ndarray | None, threshold: float) -> float:
    """The sum of a per-move array (T-1,) over the moves until the decision (undecided: every
    move)."""
    if values is None:
        return float("nan")
    views = int(views_to_decision(rec.probs[None], threshold)[0])
    n = (views if views > 0 else rec.probs.shape[0]) - 1
    return float(np.sum(np.asarray(values)[:n]))


def point(recs: Sequence[EpisodeRecord], threshold: float) -> dict[str, Any]:
    """One policy at one lambda: rate at T_max [Wilson], mean travel, duration, views and episode
    seconds."""
    correct = [int(np.argmax(r.probs[-1]) == r.class_index) for r in recs]
    views = views_to_decision(np.stack([r.probs for r in recs]), threshold)
    t_max = recs[0].probs.shape[0]
    ci = wilson(sum(correct), len(correct))
    return {
        "episodes": len(recs),
        "rate_t_max": float(np.mean(correct)),
        "rate_t_max_ci95": ci,
        "travel_rad": float(np.mean([_to_decision(r, r.travel_rad, threshold) for r in recs])),
        "duration_s": float(np.mean([_to_decision(r, r.duration_s, threshold) for r in recs])),
        "views": float(np.mean(np.where(views > 0, views, t_max))),
        "episode_seconds": float(np.mean([r.seconds for r in recs])),
    }


def against(
    recs: Sequence[EpisodeRecord], ref: Sequence[EpisodeRecord], threshold: float
) -> dict[str, Any]:
    """Paired differences to the reference over the episodes both ran: rate at T_max, travel,
    duration."""
    cmp = compare_settings(recs, ref, threshold)
    if not cmp.get("pairs"):
        return {"pairs": 0}
    index = {(r.class_index, r.episode): r for r in ref}
    mine = {(r.class_index, r.episode): r for r in recs}
    keys = [k for k in mine if k in index]
    dur_a = np.array([_to_decision(mine[k], mine[k].duration_s, threshold) for k in keys])
    dur_b = np.array([_to_decision(index[k], index[k].duration_s, threshold) for k in keys])
    out: dict[str, Any] = {"pairs": cmp["pairs"], "rate_t_max": cmp["rate_at_t"][-1]}
    if "travel_rad" in cmp:
        out["travel_rad"] = cmp["travel_rad"]
        ta = np.array([_to_decision(mine[k], mine[k].travel_rad, threshold) for k in keys])
        tb = np.array([_to_decision(index[k], index[k].travel_rad, threshold) for k in keys])
        out["travel_ratio"] = float(ta.mean() / tb.mean()) if tb.mean() > 0 else None
    if np.all(np.isfinite(dur_a)) and np.all(np.isfinite(dur_b)):
        out["duration_s"] = paired_difference(dur_a, dur_b).to_dict()
    return out


def front(ns: argparse.Namespace, threshold: float) -> dict[str, Any]:
    """Every lambda's points and paired differences (module docstring)."""
    rows: dict[str, Any] = {}
    for lam in ns.lambdas:
        path = _lambda_dir(ns.out, lam) / EPISODES_FILE
        _, records = read_episodes(path)
        ref = records.get(ns.reference)
        per: dict[str, Any] = {}
        for name, recs in sorted(records.items()):
            per[name] = point(recs, threshold)
            if ref is not None and name != ns.reference:
                per[name]["vs_" + ns.reference] = against(recs, ref, threshold)
        rows[f"{lam:g}"] = per
    return {
        "scenario": ns.scenario,
        "reference": ns.reference,
        "threshold": threshold,
        "lambdas": [float(v) for v in ns.lambdas],
        "points": rows,
    }


def _fmt_ci(d: dict[str, Any] | None, scale: float = 1.0, digits: int = 2) -> str:
    if not d or "difference" not in d:
        return "-"
    lo, hi = d["ci95"]
    diff = scale * d["difference"]
    return f"{diff:+.{digits}f} [{scale * lo:+.{digits}f}, {scale * hi:+.{digits}f}]"


def table(result: dict[str, Any]) -> str:
    ref = result["reference"]
    head = (
        "| lambda | setting | rate T_max % [95 %] | travel rad | duration s | views | "
        "s / episode | "
        f"rate - {ref} (points) | travel - {ref} (rad) | travel ratio | duration - {ref} (s) |"
    )
    lines = [head, "|" + "---|" * 11]
    for lam, per in result["points"].items():
        for name, p in per.items():
            ci = p["rate_t_max_ci95"]
            vs = p.get("vs_" + ref, {})
            ratio = vs.get("travel_ratio")
            lines.append(
                f"| {lam} | {name} | {100 * p['rate_t_max']:.1f} "
                f"[{100 * ci[0]:.1f}, {100 * ci[1]:.1f}] | "
                f"{p['travel_rad']:.2f} | {p['duration_s']:.2f} | {p['views']:.2f} | "
                f"{p['episode_seconds']:.2f} | {_fmt_ci(vs.get('rate_t_max'), 100.0, 1)} | "
                f"{_fmt_ci(vs.get('travel_rad'))} | {'-' if ratio is None else f'{ratio:.2f}'} | "
                f"{_fmt_ci(vs.get('duration_s'))} |"
            )
    return "\n".join(lines) + "\n"


def plot(result: dict[str, Any], path: Path) -> Path:
    ref = result["reference"]
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    names = sorted({n for per in result["points"].values() for n in per})
    for name in names:
        pts = [(lam, per[name]) for lam, per in result["points"].items() if name in per]
        x = np.array([p["travel_rad"] for _, p in pts])
        y = np.array([100 * p["rate_t_max"] for _, p in pts])
        if name == ref:
            yerr = np.array(
                [
                    [y[i] - 100 * p["rate_t_max_ci95"][0], 100 * p["rate_t_max_ci95"][1] - y[i]]
                    for i, (_, p) in enumerate(pts)
                ]
            ).T
            xerr = None
        else:
            vs = [p.get("vs_" + ref, {}) for _, p in pts]
            yerr = np.array(
                [
                    [
                        100 * (v["rate_t_max"]["difference"] - v["rate_t_max"]["ci95"][0]),
                        100 * (v["rate_t_max"]["ci95"][1] - v["rate_t_max"]["difference"]),
                    ]
                    if "rate_t_max" in v
                    else [0.0, 0.0]
                    for v in vs
                ]
            ).T
            xerr = np.array(
                [
                    [
                        v["travel_rad"]["difference"] - v["travel_rad"]["ci95"][0],
                        v["travel_rad"]["ci95"][1] - v["travel_rad"]["difference"],
                    ]
                    if "travel_rad" in v
                    else [0.0, 0.0]
                    for v in vs
                ]
            ).T
        ax.errorbar(x, y, yerr=yerr, xerr=xerr, marker="o", capsize=3, label=name)
        for (lam, _), xi, yi in zip(pts, x, y):
            ax.annotate(f"{lam}", (xi, yi), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.set_ylim(top=101.0)  # a paired bar may reach past 100 %: the rate cannot
    ax.set_xlabel("mean travel until the decision (rad)")
    ax.set_ylabel("rate at T_max (%)")
    ax.set_title(
        f"{result['scenario']}: lambda sweep (labels: lambda); bars: paired 95 % vs {ref}",
        fontsize=9,
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _write_text(path: Path, text: str) -> None:
    """Atomic: a temporary file beside ``path`` renamed over it."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, path)


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected numbers separated by commas, got {text!r}"
        ) from None


def parse(argv: Sequence[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--scenario", default="figures_cost", help="a scenario with an arm (default figures_cost)"
    )
    ap.add_argument(
        "--lambdas",
        type=_floats,
        default=[0.02, 0.05, 0.1, 0.2],
        help=f"travel_cost_per_rad values, at least {MIN_LAMBDAS} (default 0.02,0.05,0.1,0.2)",
    )
    ap.add_argument(
        "--policies",
        type=lambda s: [p for p in s.split(",") if p],
        default=["info_gain_cost", "lookahead"],
        help="policies to run, comma-separated (default info_gain_cost,lookahead)",
    )
    ap.add_argument(
        "--reference", default="info_gain_cost", help="the policy the others are paired against"
    )
    ap.add_argument("--episodes-per-class", type=int, default=100)
    ap.add_argument(
        "--seed",
        type=int,
        default=1,
        help="master seed of the evaluation episodes (held out: not 0)",
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--train-seeds", default="", help="rl: the training bases' seeds, e.g. 0,1,2")
    ap.add_argument(
        "--seed-role",
        choices=("tuning", "held-out"),
        default=None,
        help="passed to experiment: what the seeds were for (required for --out under docs/results)",
    )
    ap.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="scenario overrides"
    )
    ap.add_argument(
        "--out", type=Path, required=True, help="output directory (one sub-directory a lambda)"
    )
    ap.add_argument("--plot-only", action="store_true", help="run nothing: read the runs in --out")
    ns = ap.parse_args(argv)
    if len(set(ns.lambdas)) < MIN_LAMBDAS or min(ns.lambdas) < 0:
        ap.error(f"--lambdas: give at least {MIN_LAMBDAS} different values >= 0, got {ns.lambdas}")
    unknown = [p for p in ns.policies if p not in POLICY_NAMES]
    if unknown:
        ap.error(f"--policies: unknown {', '.join(unknown)}; known: {', '.join(POLICY_NAMES)}")
    if ns.reference not in ns.policies:
        ap.error(f"--reference {ns.reference} must be one of --policies ({','.join(ns.policies)})")
    return ns


def main(argv: Sequence[str] | None = None) -> int:
    ns = parse(argv)
    scenario = Scenario.load(ns.scenario).replace(**parse_set_items(ns.set))
    ns.out.mkdir(parents=True, exist_ok=True)
    for lam in ns.lambdas:
        done = (_lambda_dir(ns.out, lam) / "summary.json").is_file()
        if ns.plot_only or done:
            continue
        cmd = experiment_command(ns, lam)
        print("running:", " ".join(cmd), flush=True)
        rc = subprocess.run(cmd, stdin=subprocess.DEVNULL, check=False).returncode
        if rc != 0:
            print(
                f"cost_front: the experiment of lambda {lam:g} failed (exit {rc}); "
                "its output is above",
                file=sys.stderr,
            )
            return rc
    result = front(ns, scenario.certainty_threshold)
    _write_text(ns.out / "front.json", json.dumps(result, indent=1) + "\n")
    _write_text(ns.out / "front.md", table(result))
    written = plot(result, ns.out / "front.png")
    print(table(result))
    print(f"wrote {ns.out / 'front.json'}, {ns.out / 'front.md'}, {written}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
