"""The paper-style Markdown tables of a summary (``tables.md``): rate [%] after t views, the mean views
mu_VP of the decided episodes with its 95 % confidence interval, the mean views with the undecided episodes
counted as T_max beside it, and the undecided episodes, per table of the paper (Tables 1-4,
the data of Fig. 5 and Fig. 11), and the best planned setting against the baselines."""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from avr_nodes.core.labels import run_label

from .settings import fmt_num

__all__ = ["BASELINE_LABELS", "bases_table", "best_planned", "fig5_series", "markdown_tables",
           "row_label", "table_groups"]

#: A summary (``summary.json``) as a dict; its schema is in docs/results/README.md.
Summary = dict[str, Any]


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100.0 * v:.1f}"


def _views_cell(entry: dict[str, Any]) -> str:
    m = entry.get("mean_views")
    if m is None:
        return "-"
    ci = entry.get("mean_views_ci95")
    return f"{m:.2f}" + (f" [{ci[0]:.2f}, {ci[1]:.2f}]" if ci else "")


def _views_all_cell(entry: dict[str, Any]) -> str:
    """The mean views of every episode, the undecided ones counted as T_max (``-`` in summaries without it)."""
    m = entry.get("mean_views_undecided_as_t_max")
    return "-" if m is None else f"{m:.2f}"


def _rate_row(entry: dict[str, Any]) -> str:
    """One table row: the setting, the rate [%] after t = 1..T_max views, mu_VP of the decided episodes [95 % CI],
    the mean views with the undecided episodes counted as T_max, undecided, episodes."""
    cells = [_pct(v) for v in entry["rate_at_t"]]
    return (f"| {row_label(entry)} | " + " | ".join(cells) + f" | {_views_cell(entry)} | {_views_all_cell(entry)} | "
            f"{entry['undecided']} | {entry['episodes']} |")


#: the row label of each baseline (every policy but the planned rl), as in the paper's tables
BASELINE_LABELS = {"random": "Unplanned (random)", "info_gain": "Information gain",
                   "info_gain_cost": "Information gain − λ × travel (info_gain_cost)"}


def row_label(entry: dict[str, Any], drop: Sequence[str] = ()) -> str:
    if entry["policy"] != "rl":
        label = BASELINE_LABELS.get(entry["policy"], entry["policy"])
        extra = {k: v for k, v in entry["setting"].items() if k not in drop}
        return label + (" " + ", ".join(f"{k}={fmt_num(v)}" for k, v in extra.items()) if extra else "")
    short = {"gamma": "γ", "kernel_width": "D", "n_train": "N_R", "n_components": "N_c", "between_class": "B",
             "reward": "reward", "background": "background", "train_seed": "base"}
    parts = [f"{short[k]}={fmt_num(v)}" for k, v in entry["setting"].items() if k not in drop]
    return "planned (rl)" + (" " + ", ".join(parts) if parts else " (scenario defaults)")


def markdown_tables(summary: Summary) -> str:
    """Paper-style tables of a summary: rate [%] after t views, mean views of the decided episodes with 95 % CI,
    mean views with the undecided ones counted as T_max, undecided."""
    t_max = summary["t_max"]
    pols = summary["policies"]
    lines = [f"# Results: {run_label(summary['scenario'], summary.get('object_set', ''), quote='`')}", ""]
    lines.append(f"Seed {summary['seed']}, {summary['episodes_per_class']} evaluation episodes per class and setting "
                 f"(paper: {summary['paper_episodes_per_class']}), classes {', '.join(summary['class_names'])}, "
                 f"T_max = {t_max}, certainty threshold {summary['certainty_threshold']}. "
                 f"Run time {summary['run_time_seconds']['total']:.0f} s on {summary['workers']} worker(s) "
                 f"(prepare {summary['run_time_seconds']['prepare']:.0f} s, "
                 f"evaluate {summary['run_time_seconds']['evaluate']:.0f} s).")
    if summary.get("interrupted"):
        lines += ["", f"**Interrupted**: {summary.get('episodes_finished', 0)} of {summary.get('episodes_planned', 0)} "
                  "planned episodes finished; the numbers are those of the finished episodes only (resume the run "
                  "with its command and `--resume`)."]
    if summary.get("train_seeds"):
        seeds = ", ".join(str(t) for t in summary["train_seeds"])
        lines += ["", f"Experience bases trained with seed(s) {seeds} (the training episodes' "
                  "seed, `--train-seeds`; the evaluation episodes' is the seed above)."]
    if summary.get("seed_role"):
        lines += ["", f"Seed role: **{summary['seed_role']}** (docs/results/README.md: settings "
                  "are chosen on tuning seeds and reported on held-out ones)."]
    if summary.get("command"):
        lines += ["", f"Command: `{summary['command']}`"]
    overrides = (summary.get("config") or {}).get("overrides")
    if overrides:
        lines += ["", "Scenario parameters changed for this run (`--set`): "
                  + ", ".join(f"{k} = {v}" for k, v in overrides.items()) + "."]
    if "theoretical_min_views" in summary:
        lines += ["", f"Theoretical minimum of the mean views (paper 6.1.1): {summary['theoretical_min_views']:.4f}."]
    lines.append("")
    titles = {
        "table1": "Table 1: classification rate [%] after t views, mean views μ_VP to certainty >= threshold",
        "table2": "Table 2: extreme kernel widths D (γ = 0)",
        "fig5": "Fig. 5 data: mean views against N_R",
        "table3": "Table 3: 2-D figures, class-certainty reward (Eq. 37)",
        "table4": "Table 4: 2-D figures, entropy reward (Eq. 33)",
        "fig11": "Fig. 11 data: clutter, rate [%] after t views per background",
        "pooled": "Pooled over all backgrounds",
    }
    groups = table_groups(pols)
    head = ("| setting | " + " | ".join(f"t={t}" for t in range(1, t_max + 1))
            + " | μ_VP decided [95 % CI] | μ_VP undecided = T_max | undecided | n |")
    sep = "|---|" + "---:|" * t_max + "---|---:|---:|---:|"
    for g in [g for g in titles if g in groups]:
        names = groups[g]
        # baselines first, like the paper's "Unplanned" row
        names = sorted(names, key=lambda n: (pols[n]["policy"] == "rl", names.index(n)))
        lines += [f"## {titles[g]}", "", head, sep]
        lines += [_rate_row(pols[n]) for n in names]
        lines.append("")
        if g == "fig11":
            lines += _pose_error_table(pols, names, t_max)
        if g == "fig5":
            lines += _fig5_table(summary, names)
    best = best_planned(summary)
    if best is not None:
        lines += ["## Best planned setting against the baselines", ""]
        lines += [f"Best planned setting by rate at t=2 (ties: t=3, then fewer views): `{best}`.", ""]
        lines += [head, sep]
        lines += [_rate_row(pols[n]) for n in [best] + [n for n in pols if pols[n]["policy"] != "rl"
                                                        and n in _comparable(pols, best)]]
        lines.append("")
    lines += _interval_tables(summary)
    lines += bases_table(summary)
    return "\n".join(lines) + "\n"


def _spread_cell(ob: dict[str, Any], t: int) -> str:
    """``mean ± sd [min, max]`` of the rate at t over the bases, in %."""
    m, sd, lo, hi = (ob[f"rate_at_t_{k}"][t - 1] for k in ("mean", "sd", "min", "max"))
    if m is None:
        return "-"
    return f"{_pct(m)} ± {_pct(sd) if sd is not None else '-'} [{_pct(lo)}, {_pct(hi)}]"


def bases_table(summary: Summary) -> list[str]:
    """The rows run on several experience bases (``--train-seeds``): the rate per base, the mean ±
    the standard deviation over the bases [min, max], and the pooled rate of all their episodes with
    its Wilson interval."""
    pols, t_max = summary["policies"], summary["t_max"]
    rows = [n for n, e in pols.items() if "over_bases" in e]
    if not rows:
        return []
    ts = sorted({min(2, t_max), t_max})
    out = ["## Training variance: several experience bases", "",
           "Each row below ran on one experience base per training seed (`--train-seeds`), on the "
           "same evaluation episodes. Per t: the rate of each base, the mean ± the sample standard "
           "deviation over the bases [min, max], and the rate pooled over all their episodes with "
           "its Wilson 95 % interval (it counts episodes, not bases: the spread over the bases is "
           "the training variance it leaves out).", "",
           "| setting | training seeds | "
           + " | ".join(f"t={t} per base | t={t} over bases | t={t} pooled [95 % CI]" for t in ts)
           + " | undecided per base |",
           "|---|---|" + "---:|---:|---:|" * len(ts) + "---:|"]
    for n in rows:
        e, ob = pols[n], pols[n]["over_bases"]
        bases = [b for b, x in pols.items() if x.get("base_of") == n]
        cis = e.get("rate_at_t_ci95") or [None] * t_max
        cells = []
        for t in ts:
            per_base = ", ".join(_pct(pols[b]["rate_at_t"][t - 1]) for b in bases)
            cells += [per_base, _spread_cell(ob, t),
                      f"{_pct(e['rate_at_t'][t - 1])}{_ci_pct(cis[t - 1])}"]
        seeds = ", ".join(str(x) for x in ob["train_seeds"])
        undecided = ", ".join(str(u) for u in ob["undecided"])
        out.append(f"| {row_label(e)} | {seeds} | " + " | ".join(cells) + f" | {undecided} |")
    return out + [""]


def _ci_pct(ci: Sequence[float] | None) -> str:
    return "" if not ci else f" [{100.0 * ci[0]:.1f}, {100.0 * ci[1]:.1f}]"


def _difference_cell(d: dict[str, Any] | None, scale: float = 100.0, digits: int = 1) -> str:
    """``+3.5 [+0.5, +6.5]``, or ``no measured difference (+0.5 [-2.0, +3.0])`` when the interval contains 0."""
    if not d or "difference" not in d:
        return "-"
    v, (lo, hi) = d["difference"] * scale, (c * scale for c in d["ci95"])
    text = f"{v:+.{digits}f} [{lo:+.{digits}f}, {hi:+.{digits}f}]"
    return text if d.get("measured") else f"no measured difference ({text})"


def _interval_tables(summary: Summary) -> list[str]:
    """The rates at t = 2 and at T_max with their Wilson 95 % intervals, and every planned setting's paired
    differences against the baselines (summaries without intervals: nothing)."""
    pols, t_max = summary["policies"], summary["t_max"]
    if not any("rate_at_t_ci95" in e for e in pols.values()):
        return []
    ts = sorted({min(2, t_max), t_max})
    out = ["## 95 % intervals", "",
           "Rates [%] with their Wilson score intervals; differences of a setting against a baseline are paired (the "
           "same episodes: start poses and noise streams), mean difference with a paired bootstrap 95 % interval "
           "(docs/results/README.md). An interval that contains 0 is no measured difference. A calibrated certainty is "
           "wrong at most 1 - threshold of the time when it reaches the threshold.", "",
           "| setting | " + " | ".join(f"rate t={t} [95 % CI]" for t in ts)
           + f" | wrong at certainty >= {summary['certainty_threshold']:g} [95 % CI] |",
           "|---|" + "---:|" * (len(ts) + 1)]
    for e in pols.values():
        if "base_of" in e:  # one of several bases: its pooled row stands for it (bases_table)
            continue
        cis = e.get("rate_at_t_ci95") or [None] * t_max
        cal = e.get("calibration") or {}
        wrong = "-" if cal.get("wrong_at_decision") is None else \
            f"{_pct(cal['wrong_at_decision'])}{_ci_pct(cal.get('wrong_at_decision_ci95'))} of {cal['decided']}"
        out.append(f"| {row_label(e)} | " + " | ".join(
            f"{_pct(e['rate_at_t'][t - 1])}{_ci_pct(cis[t - 1])}" for t in ts) + f" | {wrong} |")
    out.append("")
    comp = summary.get("comparisons") or {}
    rows = [(n, base, c) for n, bases in comp.items() for base, c in bases.items()
            if c.get("pairs") and "base_of" not in pols.get(n, {})]
    if rows:
        travel = any("travel_rad" in c for _, _, c in rows)
        out += ["| setting | against | " + " | ".join(f"rate t={t}, points" for t in ts)
                + " | views (undecided = T_max) |" + (" travel, rad |" if travel else ""),
                "|---|---|" + "---:|" * (len(ts) + 1) + ("---:|" if travel else "")]
        for n, base, c in rows:
            cells = [_difference_cell(c["rate_at_t"][t - 1]) for t in ts]
            cells.append(_difference_cell(c.get("views_undecided_as_t_max"), 1.0, 2))
            if travel:
                cells.append(_difference_cell(c.get("travel_rad"), 1.0, 2))
            out.append(f"| {row_label(pols[n])} | {BASELINE_LABELS.get(pols[base]['policy'], base)} | "
                       + " | ".join(cells) + " |")
        out.append("")
    return out


def table_groups(pols: dict[str, Any]) -> dict[str, list[str]]:
    """Table/figure group -> policy names, in summary order; groups without a planned row are dropped
    (the baselines belong to every table, but a table of baselines alone repeats another one)."""
    groups: dict[str, list[str]] = {}
    for name, e in pols.items():
        if "base_of" in e:  # one of several training bases: its pooled row is in the tables
            continue
        for g in e.get("groups", []):
            groups.setdefault(g, []).append(name)
    return {g: names for g, names in groups.items() if any(pols[n]["policy"] == "rl" for n in names)}


def _pose_error_table(pols: dict[str, Any], names: Sequence[str], t_max: int) -> list[str]:
    rows = [n for n in names if "pose_error_at_t" in pols[n]]
    if not rows:
        return []
    out = ["Mean absolute pose error [degrees] after t views of the reported pose estimate (that of the most "
           "probable class; horizontal = azimuth, vertical = elevation):", "",
           "| setting | axis | " + " | ".join(f"t={t}" for t in range(1, t_max + 1)) + " |",
           "|---|---|" + "---:|" * t_max]
    for n in rows:
        for axis, vals in pols[n]["pose_error_at_t"].items():
            out.append(f"| {row_label(pols[n])} | {axis} | " +
                       " | ".join("-" if v is None else f"{v:.1f}" for v in vals) + " |")
    return out + [""]


def _fig5_table(summary: Summary, names: Sequence[str]) -> list[str]:
    out: list[str] = []
    for key, title, fmt in (("mean_views", "Mean views μ_VP of the decided episodes", "{:.2f}"),
                            ("mean_views_undecided_as_t_max", "Mean views, undecided episodes counted as T_max",
                             "{:.2f}"),
                            ("undecided_share", "Share of undecided episodes", "{:.1%}")):
        series = fig5_series(summary, names, key)
        if not series:
            continue
        nrs = sorted({nr for pts in series.values() for nr, _ in pts})
        out += [f"{title}, averaged over D, against N_R (Fig. 5):", "",
                "| γ | " + " | ".join(f"N_R={nr}" for nr in nrs) + " |", "|---|" + "---:|" * len(nrs)]
        for g, pts in series.items():
            d = dict(pts)
            out.append(f"| {g:g} | " + " | ".join(fmt.format(d[nr]) if nr in d else "-" for nr in nrs) + " |")
        out.append("")
    return out


def _comparable(pols: dict[str, Any], name: str) -> list[str]:
    """Baselines evaluated under the same conditions (N_c, background) as the setting ``name``."""
    ref = pols[name]["setting"]
    return [n for n, e in pols.items() if e["policy"] != "rl" and all(
        e["setting"].get(k) == ref.get(k) for k in ("n_components", "between_class", "background"))]


def best_planned(summary: Summary) -> str | None:
    """The rl setting with the highest rate at t=2 (then t=3, then the fewest mean views)."""
    cands = [n for n, e in summary["policies"].items()
             if e["policy"] == "rl" and "pooled" not in e.get("groups", []) and "base_of" not in e]
    if not cands:
        return None

    def key(n: str) -> tuple:
        r = summary["policies"][n]["rate_at_t"]
        mv = summary["policies"][n]["mean_views"]
        return (-(r[1] or 0.0) if len(r) > 1 else 0.0, -(r[2] or 0.0) if len(r) > 2 else 0.0,
                mv if mv is not None else math.inf)

    return min(cands, key=key)


def fig5_series(summary: Summary, names: Sequence[str],
                key: str = "mean_views") -> dict[float, list[tuple[int, float]]]:
    """``key`` (default the mean views) averaged over D, per gamma, against N_R (the paper's Fig. 5).
    ``undecided_share`` is the share of undecided episodes."""
    pols = summary["policies"]
    acc: dict[float, dict[int, list[float]]] = {}
    for n in names:
        e = pols[n]
        s = e["setting"]
        value = e["undecided"] / e["episodes"] if key == "undecided_share" else e.get(key)
        if e["policy"] != "rl" or "n_train" not in s or value is None:
            continue
        acc.setdefault(float(s.get("gamma", float("nan"))), {}).setdefault(int(s["n_train"]), []).append(value)
    return {g: sorted((nr, float(np.mean(v))) for nr, v in d.items()) for g, d in sorted(acc.items())}

