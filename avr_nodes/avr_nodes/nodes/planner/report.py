"""The planner's report: the per-step console table (printed as the steps happen), the decision or failure
line, the summary and the per-episode plot.

The table is the one ``replay`` prints too (with a ``match`` column); the planner's rows add the move
actually executed (from the reached camera poses) beside the commanded one, marked ``reflected`` where
the commanded target left the elevation band (``STEP_HEADER``, ``format_step``). In recognize mode (operation,
no ground truth) the table has no true class and no pose error (``RECOGNIZE_HEADER``), the decision line gives
the class, certainty, pose estimate and views without correct / WRONG, and the summary counts the decisions per
class instead of a recognition rate. The plot is a PNG
(matplotlib's Agg backend): per step the belief over pose per class, and the certainty curve (Eq. 16's
maximum).
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .outcome import FailedEpisode
from .records import GraphEpisode, GraphStep

Printer = Callable[[str], object]

TABLE_HEADER = f"{'t':>3}  {'move (deg)':>18}  {'top class':>12}  {'certainty':>9}  {'true class':>12}  {'pose err':>9}"

#: the planner's table: ``TABLE_HEADER`` and the executed move (``format_step``)
STEP_HEADER = f"{TABLE_HEADER}  {'executed (deg)':>18}"
#: the planner's table in recognize mode: no true class, no pose error
RECOGNIZE_HEADER = f"{'t':>3}  {'move (deg)':>18}  {'top class':>12}  {'certainty':>9}  {'executed (deg)':>18}"


def _move_text(move: np.ndarray) -> str:
    return "[" + ", ".join(f"{m:+7.1f}" for m in move) + "]"


def format_row(t: int, move: np.ndarray | None, top_class: str, certainty: float, true_class: str,
               pose_error: float | None) -> str:
    """One line of the table under :data:`TABLE_HEADER`."""
    shown = "start" if move is None else _move_text(move)
    err = "" if pose_error is None else f"{pose_error:6.1f}"
    return f"{t:>3}  {shown:>18}  {top_class:>12}  {certainty:9.3f}  {true_class:>12}  {err:>9}"


def format_step(step: GraphStep, true_class: str | None) -> str:
    """The table line of a planner step (under :data:`STEP_HEADER`; without a true class, recognize mode, under
    :data:`RECOGNIZE_HEADER`): the commanded move, ..., the executed move (blank when unknown) and ``reflected``
    where the commanded target left the band."""
    if true_class is None:
        shown = "start" if step.move is None else _move_text(step.move)
        row = f"{step.t:>3}  {shown:>18}  {step.top_class:>12}  {step.certainty:9.3f}"
    else:
        row = format_row(step.t, step.move, step.top_class, step.certainty, true_class, step.pose_error)
    if step.executed_move is None:
        return row
    return f"{row}  {_move_text(step.executed_move):>18}" + ("  reflected" if step.left_band else "")


def console(line: str) -> None:
    """The default printer: standard output, flushed per line (a log file or pipe sees each step as it happens)."""
    print(line, flush=True)


def print_heading(res: GraphEpisode, printer: Printer = console) -> None:
    """The episode's heading and the table header."""
    truth = "" if res.true_class is None else f"true class {res.true_class}, "
    printer(f"\nepisode {res.episode} (seed {res.seed}, {res.mode}): {truth}start pose "
            f"{np.round(res.start_pose, 1).tolist()} deg")
    printer(RECOGNIZE_HEADER if res.true_class is None else STEP_HEADER)


#: why an episode stopped, in words (the termination's reasons, ``core.termination``)
STOP_REASONS = {"certainty": "the certainty threshold was reached", "t_max": "the step limit was reached"}


def views_text(n: int) -> str:
    """'1 view', '2 views'."""
    return f"{n} view{'' if n == 1 else 's'}"


def decision_line(class_name: str, certainty: float, reason: str, views: int) -> str:
    """``decision: A1 after 2 views (certainty 0.970: the certainty threshold was reached)``."""
    why = STOP_REASONS.get(reason, reason or "no reason given")
    return f"decision: {class_name} after {views_text(views)} (certainty {certainty:.3f}: {why})"


def print_decision(res: GraphEpisode, printer: Printer = console) -> None:
    """The decision line of a completed episode."""
    d = res.decision
    assert d is not None
    line = decision_line(d.class_name, d.certainty, d.reason, d.views)
    if res.true_class is None:  # recognize: what was decided, nothing to score it against
        pose = "unknown" if d.pose_deg is None else f"{np.round(d.pose_deg, 1).tolist()} deg"
        printer(f"{line}, pose {pose}")
        return
    printer(f"{line} -- {'correct' if res.correct else 'WRONG, true ' + res.true_class}")


def print_episode(res: GraphEpisode, printer: Printer = console) -> None:
    """The episode's heading, its table and the decision line, at once (a finished episode)."""
    print_heading(res, printer)
    for s in res.steps:
        printer(format_step(s, res.true_class))
    print_decision(res, printer)


def table_legend(recognize: bool) -> str:
    """The line explaining the columns of the step table (printed before the first table of a run).
    """
    scored = "" if recognize else ("; true class, pose err: the placed object and the pose "
                                   "estimate's error (deg)")
    return ("the tables below: t: the view; move: the commanded move, azimuth[, elevation] deg, "
            "'start' the first view; top class and its certainty (Eq. 16)" + scored + "; executed: "
            "the move the camera made, from the reached poses; reflected: the commanded target left "
            "the elevation band and was reflected back into it")


class StepPrinter:
    """An ``EpisodeObserver`` printing the table while the episode runs: the heading when it starts, each row
    when its view is recorded. ``current`` is the episode being printed (its steps so far)."""

    def __init__(self, printer: Printer = console) -> None:
        self.printer = printer
        self.current: GraphEpisode | None = None
        # the tables whose columns were explained (recognize or not)
        self._explained: set[bool] = set()

    def started(self, episode: GraphEpisode) -> None:
        self.current = episode
        recognize = episode.true_class is None
        if recognize not in self._explained:  # the first table of its kind: a legend line before it
            self._explained.add(recognize)
            self.printer(table_legend(recognize))
        print_heading(episode, self.printer)

    def stepped(self, episode: GraphEpisode, step: GraphStep) -> None:
        self.printer(format_step(step, episode.true_class))


def print_failure(failed: FailedEpisode, printer: Printer = console) -> None:
    """The line of a failed episode (its table so far is printed already): the reason."""
    views = len(failed.steps)
    printer(f"episode {failed.episode} (seed {failed.seed}) FAILED after {views_text(views)}: "
            f"{failed.reason}")


def print_summary(results: Sequence[GraphEpisode], printer: Printer = console,
                  failures: Sequence[FailedEpisode] = (), not_run: int = 0,
                  label: str = "") -> None:
    """Recognition rate and mean number of views of the completed episodes; the failed ones counted
    apart. ``label`` (e.g. 'scenario cups, object set blocks') names what ran."""
    head = f"\nsummary: {len(results) + len(failures) + not_run} episodes"
    tail = f" ({label})" if label else ""
    if failures:
        head += f", {len(failures)} failed (episode {', '.join(str(f.episode) for f in failures)})"
    if not_run:
        head += f", {not_run} not run"
    if not results:
        printer(head + ", none completed" + tail)
        return
    views = np.mean([len(r.steps) for r in results])
    of = f" of the {len(results)} completed" if failures or not_run else ""
    travels = [r.travel_rad for r in results]
    if all(t is not None for t in travels):  # the arm's travel, when the simulator (or a driver) reports it
        of += f", mean arm travel {np.mean([t for t in travels if t is not None]):.2f} rad"
    if any(r.true_class is None for r in results):  # recognize: no ground truth, the decisions per class
        counts = Counter(r.decision.class_name for r in results if r.decision is not None)
        decided = ", ".join(f"{name} x{n}" for name, n in sorted(counts.items()))
        printer(f"{head}, mean views {views:.2f}{of}; decisions: {decided}{tail}")
        return
    rate = np.mean([r.correct for r in results])
    printer(f"{head}, recognition rate {rate:.3f}, mean views {views:.2f}{of}{tail}")


def plot_episode(result: GraphEpisode, path: Path, class_names: Sequence[str], threshold: float | None = None) -> Path:
    """PNG: per step the camera image of the view (what the feature extractor saw, when the planner received it)
    beside the belief over pose for every class (1-D: weighted histogram over azimuth; 2-D: particles over azimuth
    x elevation, dot area ~ weight; x: the true pose), and the certainty curve with the certainty ``threshold``
    (when given) as a dashed line. The legend goes above the first panel, in columns that fit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    n = len(result.steps)
    rows_legend = int(np.ceil(len(class_names) / 4))
    with_images = any(s.image is not None for s in result.steps)
    fig = plt.figure(figsize=(8.6 if with_images else 7, 1.6 * (n + 1) + 0.5 + 0.18 * rows_legend))
    grid = fig.add_gridspec(n + 1, 2 if with_images else 1, width_ratios=[1, 4.5] if with_images else [1])
    axes = np.array([[fig.add_subplot(grid[i, -1])] for i in range(n)] + [[fig.add_subplot(grid[n, :])]])
    if with_images:
        for i, step in enumerate(result.steps):
            _show_image(fig.add_subplot(grid[i, 0]), step.image, step.t)
    bins = np.linspace(0.0, 360.0, 73)
    for ax, step in zip(axes[:n, 0], result.steps):
        b = step.belief
        assert b is not None, "plot_episode needs every step's belief: plot before GraphEpisode.drop_beliefs"
        wmax = float(b.weights.max()) or 1.0
        for k, name in enumerate(class_names):
            sel = b.classes == k
            lw = 1.2 if name == result.true_class else 0.8
            if b.space.dims == 1:
                hist, _ = np.histogram(b.poses[sel, 0], bins=bins, weights=b.weights[sel])
                ax.plot(0.5 * (bins[1:] + bins[:-1]), hist, label=name, lw=lw)
            else:  # azimuth x elevation: a dot per particle, its area in proportion to the weight
                ax.scatter(b.poses[sel, 0], b.poses[sel, 1], s=0.5 + 40.0 * b.weights[sel] / wmax, label=name,
                           alpha=0.6, linewidths=0)
        if step.true_pose is not None and result.true_class is not None:  # ground truth: evaluate / train only
            if b.space.dims == 1:
                ax.axvline(step.true_pose[0], color="k", ls=":", lw=0.8)
            else:
                ax.plot(step.true_pose[0], step.true_pose[1], "kx", ms=6)
        if b.space.dims == 2:
            ax.set_ylim(*b.space.elevation_range)
        ax.set_xlim(0, 360)
        ax.set_ylabel(f"t={step.t}" + ("" if b.space.dims == 1 else "\nelev."))
    first = result.steps[0].belief
    assert first is not None  # checked in the loop above
    over = "azimuth" if first.space.dims == 1 else "azimuth x elevation"
    truth = "" if result.true_class is None else f" (true: {result.true_class})"
    # the class names four a row between the title and the first panel: ten classes fit too
    axes[0, 0].set_title(f"episode {result.episode}: belief over {over} per class{truth}", pad=4 + 9 * rows_legend)
    axes[0, 0].legend(fontsize=6, ncol=min(len(class_names), 4), loc="lower center", bbox_to_anchor=(0.5, 1.0),
                      frameon=False, borderaxespad=0.2)
    axes[n - 1, 0].set_xlabel("azimuth (deg)")
    ax = axes[n, 0]
    ax.plot([s.t for s in result.steps], [s.certainty for s in result.steps], "o-", label="certainty")
    if threshold is not None:
        ax.axhline(threshold, color="0.4", ls="--", lw=0.8, label=f"threshold {threshold:g}")
        ax.legend(fontsize=6, loc="lower right")
    ax.set_ylim(0, 1.0)
    ax.set_xlim(0.5, max(n, 1) + 0.5)  # one view: an axis around t = 1, not 0.95..1.05
    ax.xaxis.set_major_locator(MaxNLocator(integer=True, min_n_ticks=1))
    if n <= 10:
        ax.set_xticks(range(1, n + 1))
    ax.set_xlabel("views")
    ax.set_ylabel("certainty")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def _show_image(ax: Any, image: np.ndarray | None, t: int) -> None:
    """The camera image of view ``t`` on ``ax`` (mono in grey), or a note that the planner did not receive it."""
    ax.set_xticks([])
    ax.set_yticks([])
    if image is None:
        ax.text(0.5, 0.5, "no image", ha="center", va="center", fontsize=7, transform=ax.transAxes)
    else:
        ax.imshow(image, cmap="gray" if image.ndim == 2 else None, vmin=0, vmax=255)
    ax.set_title(f"view {t}", fontsize=7, pad=2)
