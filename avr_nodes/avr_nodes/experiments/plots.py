"""PNG plots of a summary (matplotlib, Agg backend): the rate against t per table, the mean views against
N_R (the paper's Fig. 5), and the rate and pose errors per step and background (Fig. 11)."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from .settings import BACKGROUNDS
from .tables import Summary, best_planned, fig5_series, row_label, table_groups

__all__ = ["write_plots"]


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
    return written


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
        if e["policy"] == "random":
            style.update(color="black", ls="--")
        elif e["policy"] == "info_gain":
            style.update(color="tab:red", ls=":")
        elif many:
            style.update(lw=0.8, marker=None, alpha=0.6)
        label = row_label(e) if not (many and e["policy"] == "rl") else None
        ax.plot(t, _percent(e["rate_at_t"]), label=label, **style)
    if many:
        best = best_planned({**summary, "policies": {n: pols[n] for n in rl_names}})
        if best:
            ax.plot(t, _percent(pols[best]["rate_at_t"]),
                    color="tab:blue", lw=2.5, marker="o", label=f"best planned: {row_label(pols[best])}")
        ax.plot([], [], color="grey", lw=0.8, label=f"other planned settings ({len(rl_names) - 1})")
    ax.set_xlabel("views t")
    ax.set_ylabel("classification rate [%]")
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
    colors = {"rl": "tab:blue", "random": "black", "info_gain": "tab:red"}
    for j, bg in enumerate(bgs):
        for n in names:
            e = pols[n]
            if e["setting"].get("background") != bg:
                continue
            c = colors[e["policy"]]
            lab = {"rl": "planned", "random": "random", "info_gain": "info gain"}[e["policy"]]
            axes[0, j].plot(t, _percent(e["rate_at_t"]),
                            color=c, marker="o", label=lab)
            pe = e.get("pose_error_at_t", {})
            for axis, ls in (("azimuth", "-"), ("elevation", "--")):
                if axis in pe:
                    axes[1, j].plot(t, [np.nan if v is None else v for v in pe[axis]], color=c, ls=ls,
                                    label=f"{lab}, {'horizontal' if axis == 'azimuth' else 'vertical'}")
        axes[0, j].set_title(f"background: {bg}")
        axes[0, j].set_ylabel("classification rate [%]")
        axes[1, j].set_ylabel("pose error [deg]")
        axes[1, j].set_xlabel("views t")
        for a in axes[:, j]:
            a.grid(alpha=0.3)
            a.set_xticks(t)
        axes[0, j].legend(fontsize=7)
        axes[1, j].legend(fontsize=6)
    return _save(plt, fig, out / f"{summary['scenario']}_fig11.png",
                 f"{summary['scenario']}: Fig. 11, planned against random")


def _save(plt: ModuleType, fig: Any, path: Path, title: str | None = None) -> Path:
    """Title (optional), tight layout, the PNG at 110 dpi; the figure closed."""
    if title is not None:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _percent(values: Sequence[float | None]) -> np.ndarray:
    """Rates in percent, None (no value) as NaN (a gap in the line)."""
    return 100.0 * np.array([np.nan if v is None else v for v in values])


