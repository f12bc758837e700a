"""The tables of docs/results/views_sectors from its stored runs: recognition rate at t = 2 and at T_max with Wilson
95 % intervals against the reachable azimuth sector, the paired differences of each sector against 360 degrees, and
those of rl against the baselines at each sector.

Usage: ``python tools/views_sectors.py DIR [--plot PNG]`` where DIR holds one run folder per scenario and sector
(``<name>_<sector>/summary.json`` and ``episodes.jsonl``, written by ``experiment``; ``tools/views_sectors_runs.sh``).
Every number comes from those files: the rates and intervals from ``summary.json``, the paired differences from the
per-episode records of ``episodes.jsonl`` (episodes of the same ``(class_index, episode)`` share their start pose and
the filter's and policy's streams; ``experiments.intervals.compare_settings``: a seeded paired bootstrap interval).
An interval that contains 0 is written as "no measured difference". Prints Markdown; ``--plot`` also draws the
rates with their intervals against the sector, one panel per scenario and t.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "avr_nodes"))

from avr_nodes.experiments.intervals import compare_settings  # noqa: E402
from avr_nodes.experiments.provenance import read_episodes  # noqa: E402

POLICY_ORDER = ("rl", "info_gain", "random")
COLORS = {"rl": "tab:blue", "info_gain": "tab:orange", "random": "tab:green"}


def sector_of(summary: dict[str, Any]) -> float:
    """The run's reachable azimuth span, degrees (360: no view limits)."""
    sectors = summary["config"]["parameters"].get("view_azimuth_sectors") or []
    return float(sum(hi - lo for lo, hi in sectors)) if sectors else 360.0


def runs(folder: Path) -> list[dict[str, Any]]:
    out = []
    for path in sorted(folder.glob("*/summary.json")):
        summary = json.loads(path.read_text())
        _, records = read_episodes(path.parent / "episodes.jsonl")
        for name, entry in summary["policies"].items():
            out.append({"scenario": summary["scenario"], "sector": sector_of(summary), "setting": name,
                        "policy": entry["policy"], "entry": entry, "records": records[name], "run": path.parent.name,
                        "t_max": int(summary["t_max"]), "threshold": float(summary["certainty_threshold"])})
    return out


def pct(rate: float, ci: list[float] | None) -> str:
    return f"{100 * rate:.1f} [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]" if ci else f"{100 * rate:.1f}"


def diff(d: dict[str, Any]) -> str:
    text = f"{100 * d['difference']:+.1f} [{100 * d['ci95'][0]:+.1f}, {100 * d['ci95'][1]:+.1f}]"
    contains_zero = d["ci95"][0] <= 0.0 <= d["ci95"][1]
    return f"no measured difference ({text})" if contains_zero else f"**{text}**"


def key(r: dict[str, Any]) -> tuple[str, int, float]:
    return (r["scenario"], POLICY_ORDER.index(r["policy"]) if r["policy"] in POLICY_ORDER else 9, -r["sector"])


def main(folder: Path) -> None:
    rows = sorted(runs(folder), key=key)
    print("| scenario | policy | sector | episodes | rate t=2 [95 % CI] | rate t=T_max [95 % CI] | undecided | run |")
    print("|---|---|---:|---:|---:|---:|---:|---|")
    for r in rows:
        e, t = r["entry"], r["t_max"]
        print(f"| {r['scenario']} | {r['setting']} | {r['sector']:.0f}° | {e['episodes']} | "
              f"{pct(e['rate_at_t'][1], e['rate_at_t_ci95'][1])} | {pct(e['rate_at_t'][t - 1], e['rate_at_t_ci95'][t - 1])} "
              f"| {e['undecided']} | `{r['run']}` |")
    print()
    print("Paired differences against the 360-degree run of the same scenario and policy (points; the same "
          "`(class, episode)` pairs):")
    print()
    print("| scenario | policy | sector | pairs | rate t=2, points | rate t=T_max, points |")
    print("|---|---|---:|---:|---:|---:|")
    full = {(r["scenario"], r["setting"]): r for r in rows if r["sector"] >= 360.0}
    for r in rows:
        base = full.get((r["scenario"], r["setting"]))
        if base is None or r["sector"] >= 360.0:
            continue
        c = compare_settings(r["records"], base["records"], r["threshold"])
        if not c.get("pairs"):
            continue
        t = r["t_max"]
        print(f"| {r['scenario']} | {r['setting']} | {r['sector']:.0f}° vs 360° | {c['pairs']} | "
              f"{diff(c['rate_at_t'][1])} | {diff(c['rate_at_t'][t - 1])} |")
    policy_differences(rows)


def policy_differences(rows: list[dict[str, Any]]) -> None:
    """rl against random and info_gain at each sector (paired by ``(class, episode)``, across runs of one seed)."""
    print()
    print("Paired differences of rl against the baselines at the same sector (points):")
    print()
    print("| scenario | sector | rl against | pairs | rate t=2, points | rate t=T_max, points |")
    print("|---|---:|---|---:|---:|---:|")
    for r in rows:
        if r["policy"] != "rl":
            continue
        for other in rows:
            if other["policy"] in ("random", "info_gain") and (other["scenario"], other["sector"]) == (
                    r["scenario"], r["sector"]):
                c = compare_settings(r["records"], other["records"], r["threshold"])
                if c.get("pairs"):
                    t = r["t_max"]
                    print(f"| {r['scenario']} | {r['sector']:.0f}° | {other['setting']} | {c['pairs']} | "
                          f"{diff(c['rate_at_t'][1])} | {diff(c['rate_at_t'][t - 1])} |")


def plot(folder: Path, png: Path) -> None:
    """Rate at t = 2 and at T_max (Wilson 95 % bars) against the sector, per scenario and policy."""
    rows = sorted(runs(folder), key=key)
    scenarios = sorted({r["scenario"] for r in rows})
    fig, axes = plt.subplots(len(scenarios), 2, figsize=(9, 3.4 * len(scenarios)), squeeze=False)
    for i, sc in enumerate(scenarios):
        for j, (label, col) in enumerate((("t = 2", 1), ("t = T_max", -1))):
            ax = axes[i][j]
            for k, policy in enumerate(POLICY_ORDER):
                pts = sorted((r["sector"], r["entry"]) for r in rows if r["scenario"] == sc and r["policy"] == policy)
                if not pts:
                    continue
                x = [p[0] + (k - 1) * 4 for p in pts]
                y = [100 * p[1]["rate_at_t"][col] for p in pts]
                lo = [y_ - 100 * p[1]["rate_at_t_ci95"][col][0] for y_, p in zip(y, pts)]
                hi = [100 * p[1]["rate_at_t_ci95"][col][1] - y_ for y_, p in zip(y, pts)]
                ax.errorbar(x, y, yerr=[lo, hi], marker="o", capsize=3, label=policy, color=COLORS[policy])
            ax.set_title(f"{sc}: rate at {label}")
            ax.set_xticks([90, 180, 360])
            ax.set_xlabel("reachable azimuth sector [deg]")
            ax.set_ylabel("recognition rate [%]")
            ax.set_ylim(0, 102)
            ax.grid(alpha=0.3)
            ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=90)


if __name__ == "__main__":
    args = sys.argv[1:]
    if len(args) not in (1, 3) or (len(args) == 3 and args[1] != "--plot"):
        raise SystemExit("usage: python tools/views_sectors.py DIR [--plot PNG] (the run folders of "
                         "docs/results/views_sectors)")
    main(Path(args[0]))
    if len(args) == 3:
        plot(Path(args[0]), Path(args[2]))
