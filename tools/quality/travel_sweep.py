#!/usr/bin/env python3
"""Issue 18's lambda sweep on figures_cost: the rate against the arm travel, learned and greedy side by side.

Usage: travel_sweep.py --out PNG [LABEL=]SUMMARY.json [[LABEL=]SUMMARY.json ...]

Each summary is one ``experiment --scenario avr_nodes/config/figures_cost.yaml --set travel_cost_per_rad=L`` run
(any of rl, info_gain_cost, info_gain; the cost-blind info_gain is the same at every lambda, so one run of it is
enough). Prints per lambda and policy the rate after 2 views and at T_max, the mean views and the mean travel
until the decision, and the learned and greedy travel as a ratio of info_gain's (the first summary that has it),
and writes the plot (``experiments.plots.plot_rate_against_travel``). ``LABEL=`` names the series of that run's rl
row (a variant of the learned policy); runs of one label are joined in lambda order.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parents[2] / p) for p in ("avr_nodes", "sim", "avr_interfaces")]

from avr_nodes.experiments.plots import plot_rate_against_travel  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("summaries", nargs="+", help="[LABEL=]summary.json of the sweep's runs")
    p.add_argument("--out", type=Path, required=True, help="the PNG to write")
    a = p.parse_args(argv)
    runs, labels = [], []
    for arg in a.summaries:
        label, sep, name = arg.rpartition("=")
        path = Path(name if sep else arg)
        labels.append(label or None)
        try:
            runs.append(json.loads(path.read_text()))
        except (OSError, ValueError) as err:
            p.error(f"{path}: not a readable summary.json ({err})")
    blind = next((r["policies"]["info_gain"] for r in runs if "info_gain" in r["policies"]), None)
    print("| lambda | policy | rate t=2 | rate T_max | mean views | undecided | travel (rad) | travel / info_gain |")
    print("|---:|---|---:|---:|---:|---:|---:|---:|")
    rows = []
    for r, label in zip(runs, labels):
        lam = float(r["config"]["parameters"].get("travel_cost_per_rad", 0.0))
        for name, e in r["policies"].items():
            if e.get("mean_travel_rad") is None:
                continue
            series = label if label and e["policy"] == "rl" else name
            ratio = (f"{e['mean_travel_rad'] / blind['mean_travel_rad']:.2f}"
                     if blind is not None and e["policy"] != "info_gain" else "")
            rows.append((series, lam, f"| {lam:g} | {series} | {100 * e['rate_at_t'][1]:.1f} | "
                                      f"{100 * e['rate_at_t'][-1]:.1f} | {e['mean_views_undecided_as_t_max']:.2f} | "
                                      f"{e['undecided']} | {e['mean_travel_rad']:.2f} | {ratio} |"))
    for _, _, line in sorted(rows):
        print(line)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    print("wrote", plot_rate_against_travel(runs, a.out, "figures_cost: rate against arm travel, one point per λ",
                                            labels))
    return 0


if __name__ == "__main__":
    sys.exit(main())
