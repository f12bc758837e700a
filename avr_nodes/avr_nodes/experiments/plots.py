"""PNG plots of a summary (matplotlib, Agg backend): the rate against t per table, the mean views against
N_R (the paper's Fig. 5), the rate and pose errors per step and background (Fig. 11), and the rate against arm
travel of a travel-cost sweep (one summary per lambda, ``plot_rate_against_travel``)."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from .settings import BACKGROUNDS
from .tables import Summary, best_planned, fig5_series, row_label, table_groups

__all__ = ["BASELINE_STYLES", "POLICY_COLORS", "plot_rate_against_travel", "travel_points", "write_plots"]

#: one colour per policy in every plot
POLICY_COLORS = {"rl": "tab:blue", "random": "black", "info_gain": "tab:red", "info_gain_cost": "tab:orange"}
#: the baselines' line styles in the rate plots
BASELINE_STYLES: dict[str, dict[str, Any]] = {
    "random": {"color": POLICY_COLORS["random"], "ls": "--"},
    "info_gain": {"color": POLICY_COLORS["info_gain"], "ls": ":"},
    "info_gain_cost": {"color": POLICY_COLORS["info_gain_cost"], "ls": "-."},
}


def write_plots(summary: Summary, out: Path) -> list[Path]:
    """PNG plots (matplotlib Agg): rate vs t per group, Fig. 5 (views vs N_R), Fig. 11 (clutter)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written: list[Path] = []
    groups = table_groups(summary["policies"])
    for g, names in groups.items():
        if g in ("fig5", "pooled"):
            continue
        if g == "fig11":
            written.append(_plot_fig11(summary, names, out, plt))
            continue
        written.append(_plot_rates(summary, g, names, out, plt))
    if "fig5" in groups:
        written.append(_plot_fig5(summary, groups["fig5"], out, plt))
    if any(e.get("calibration", {}).get("bins") for e in summary["policies"].values()):
        written.append(_plot_calibration(summary, out, plt))
    return written


def _plot_calibration(summary: Summary, out: Path, plt: ModuleType) -> Path:
    """The reliability diagram of the terminal certainty: accuracy against mean certainty per bin, one line per
    policy setting (the best planned one and the baselines when there are many), the diagonal and the threshold."""
    pols = summary["policies"]
    # one of several training bases: its pooled row stands for it
    rl = [n for n, e in pols.items() if e["policy"] == "rl" and "base_of" not in e]
    best = best_planned(summary)
    names = [n for n, e in pols.items() if e["policy"] != "rl" and "pooled" not in e.get("groups", [])]
    names = (rl if len(rl) <= 4 else [best] if best else []) + names
    fig, ax = plt.subplots(figsize=(5.5, 5))
    ax.plot([0, 1], [0, 1], color="0.6", lw=0.8, label="calibrated")
    thr = float(summary["certainty_threshold"])
    ax.axvline(thr, color="0.4", ls="--", lw=0.8, label=f"threshold {thr:g}")
    for n in names:
        bins = pols[n].get("calibration", {}).get("bins") or []
        if bins:
            style = BASELINE_STYLES.get(pols[n]["policy"], {"color": POLICY_COLORS["rl"]})
            ax.plot([b["mean_certainty"] for b in bins], [b["accuracy"] for b in bins], marker="o",
                    label=row_label(pols[n]), **{k: v for k, v in style.items() if k != "ls"})
    ax.set_xlabel("terminal certainty (bin mean)")
    ax.set_ylabel("share correct")
    ax.set_xlim(0, 1.01)
    ax.set_ylim(0, 1.01)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    scen = summary["scenario"] or "experiment"
    return _save(plt, fig, out / f"{scen}_calibration.png", f"{scen}: is the certainty a probability?")


def _plot_rates(summary: Summary, g: str, names: Sequence[str], out: Path, plt: ModuleType) -> Path:
    """The rate against t of the settings of table ``g``; with more than six planned settings only the best
    planned one stands out (the others thin and grey)."""
    pols = summary["policies"]
    t = np.arange(1, summary["t_max"] + 1)
    scen = summary["scenario"] or "experiment"
    fig, ax = plt.subplots(figsize=(7, 4.5))
    rl_names = [n for n in names if pols[n]["policy"] == "rl"]
    many = len(rl_names) > 6
    for n in names:
        e = pols[n]
        style: dict[str, Any] = {"marker": "o", "lw": 2.0}
        if e["policy"] in BASELINE_STYLES:
            style.update(BASELINE_STYLES[e["policy"]])
        elif many:
            style.update(lw=0.8, marker=None, alpha=0.6)
        label = row_label(e) if not (many and e["policy"] == "rl") else None
        line = ax.plot(t, _percent(e["rate_at_t"]), label=label, **style)[0]
        cis = e.get("rate_at_t_ci95")
        if cis and not (many and e["policy"] == "rl"):  # the Wilson 95 % band of each drawn rate
            lo = _percent([None if c is None else c[0] for c in cis])
            hi = _percent([None if c is None else c[1] for c in cis])
            ax.fill_between(t, lo, hi, color=line.get_color(), alpha=0.12, lw=0)
    if many:
        best = best_planned({**summary, "policies": {n: pols[n] for n in rl_names}})
        if best:
            ax.plot(t, _percent(pols[best]["rate_at_t"]),
                    color="tab:blue", lw=2.5, marker="o", label=f"best planned: {row_label(pols[best])}")
        ax.plot([], [], color="grey", lw=0.8, label=f"other planned settings ({len(rl_names) - 1})")
    ax.set_xlabel("views t")
    ax.set_ylabel("classification rate [%]")
    rate_axis(ax)
    ax.set_title(f"{scen}: rate after t views ({g})")
    ax.set_xticks(t)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    return _save(plt, fig, out / f"{scen}_{g}_rate.png")


def _plot_fig5(summary: Summary, names: Sequence[str], out: Path, plt: ModuleType) -> Path:
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    panels = (("mean_views", "μ_VP, decided episodes"),
              ("mean_views_undecided_as_t_max", f"μ_VP, undecided counted as T_max = {summary['t_max']}"),
              ("undecided_share", "share of undecided episodes"))
    for ax, (key, label) in zip(axes, panels):
        for g, pts in fig5_series(summary, names, key).items():
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=f"γ = {g:g}")
        if "theoretical_min_views" in summary and key != "undecided_share":
            ax.axhline(summary["theoretical_min_views"], color="black", lw=1, ls="--", label="theoretical minimum")
        ax.set_xlabel("N_R (training episodes per class)")
        ax.set_ylabel(label + " (mean over D)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return _save(plt, fig, out / f"{summary['scenario']}_fig5_views_vs_nr.png",
                 f"{summary['scenario']}: Fig. 5, views against training")


def _plot_fig11(summary: Summary, names: Sequence[str], out: Path, plt: ModuleType) -> Path:
    pols = summary["policies"]
    t = np.arange(1, summary["t_max"] + 1)
    bgs = [b for b in BACKGROUNDS if any(pols[n]["setting"].get("background") == b for n in names)]
    fig, axes = plt.subplots(2, len(bgs), figsize=(4.2 * len(bgs), 6.5), squeeze=False, sharex=True)
    for j, bg in enumerate(bgs):
        for n in names:
            e = pols[n]
            if e["setting"].get("background") != bg:
                continue
            c = POLICY_COLORS.get(e["policy"], "tab:gray")
            lab = "planned" if e["policy"] == "rl" else e["policy"].replace("_", " ")
            axes[0, j].plot(t, _percent(e["rate_at_t"]),
                            color=c, marker="o", label=lab)
            pe = e.get("pose_error_at_t", {})
            for axis, ls in (("azimuth", "-"), ("elevation", "--")):
                if axis in pe:
                    axes[1, j].plot(t, [np.nan if v is None else v for v in pe[axis]], color=c, ls=ls,
                                    label=f"{lab}, {'horizontal' if axis == 'azimuth' else 'vertical'}")
        axes[0, j].set_title(f"background: {bg}")
        axes[0, j].set_ylabel("classification rate [%]")
        rate_axis(axes[0, j])
        axes[1, j].set_ylabel("pose error [deg]")
        axes[1, j].set_xlabel("views t")
        for a in axes[:, j]:
            a.grid(alpha=0.3)
            a.set_xticks(t)
        axes[0, j].legend(fontsize=7)
        axes[1, j].legend(fontsize=6)
    return _save(plt, fig, out / f"{summary['scenario']}_fig11.png",
                 f"{summary['scenario']}: Fig. 11, planned against random")


def travel_points(summaries: Sequence[Summary], t: int | None = None,
                  labels: Sequence[str | None] | None = None) -> dict[str, list[tuple[float, float, float]]]:
    """Per series, ``(lambda, mean travel [rad], rate)`` of every summary that has a travel figure, sorted by lambda:
    lambda is the run's ``travel_cost_per_rad``, the rate the one after ``t`` views (default T_max). A series is a
    policy, or for the rl entries of a summary with a label (``labels[i]``), that label (e.g. a variant of rl)."""
    out: dict[str, list[tuple[float, float, float]]] = {}
    for i, summary in enumerate(summaries):
        label = labels[i] if labels is not None else None
        lam = float((summary.get("config") or {}).get("parameters", {}).get("travel_cost_per_rad", 0.0))
        for e in summary["policies"].values():
            rates = e["rate_at_t"]
            rate = rates[-1] if t is None else rates[min(t, len(rates)) - 1]
            if e.get("mean_travel_rad") is None or rate is None:
                continue
            series = label if label and e["policy"] == "rl" else e["policy"]
            out.setdefault(series, []).append((lam, float(e["mean_travel_rad"]), float(rate)))
    return {k: sorted(v) for k, v in out.items()}


def plot_rate_against_travel(summaries: Sequence[Summary], path: Path, title: str = "",
                             labels: Sequence[str | None] | None = None) -> Path:
    """The rate (after 2 views and at T_max) against the mean arm travel until the decision, one point per policy
    and lambda, the points of one policy joined in lambda order and labelled with it: the learned policy and the
    greedy cost-aware one side by side, the cost-blind baselines as they are."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharex=True)
    for ax, t, name in ((axes[0], 2, "after t = 2 views"), (axes[1], None, "at T_max")):
        for n, (policy, pts) in enumerate(travel_points(summaries, t, labels).items()):
            if policy in ("info_gain", "random"):  # cost-blind: lambda does not change them; one point per run
                pts = pts[:1]
            lam, travel, rate = (np.array(v) for v in zip(*pts))
            c = POLICY_COLORS.get(policy, f"C{n + 4}")
            ax.plot(travel, 100.0 * rate, marker="o" if len(pts) > 1 else "*", ms=6 if len(pts) > 1 else 12,
                    color=c, label=policy)
            if policy not in ("info_gain", "random"):
                for x, y, lv in zip(travel, 100.0 * rate, lam):
                    ax.annotate(f"λ={lv:g}", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7, color=c)
        ax.set_xlabel("mean arm travel until the decision [rad]")
        ax.set_ylabel(f"classification rate [%] {name}")
        rate_axis(ax)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return _save(plt, fig, path, title or "rate against arm travel, one point per travel cost λ")


def _save(plt: ModuleType, fig: Any, path: Path, title: str | None = None) -> Path:
    """Title (optional), tight layout, the PNG at 110 dpi; the figure closed."""
    if title is not None:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def rate_axis(ax: Any) -> None:
    """A rate axis in percent ends at 100 (matplotlib's margin would draw it to 104 %), from 0 or the lowest rate's
    margin below, whichever is higher."""
    ax.set_ylim(max(0.0, ax.get_ylim()[0]), 100.0)


def _percent(values: Sequence[float | None]) -> np.ndarray:
    """Rates in percent, None (no value) as NaN (a gap in the line)."""
    return 100.0 * np.array([np.nan if v is None else v for v in values])


