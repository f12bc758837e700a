"""Statistics of evaluation episodes: the rate after t views, the views until the class certainty reaches
the threshold (the paper's mu_VP, section 6) with its 95 % confidence interval, and the summary entry of
one policy setting (schema in docs/results/README.md)."""
from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Sequence
from typing import Any, SupportsFloat

import numpy as np

from .records import EpisodeRecord

__all__ = [
    "certain_on_wrong_class",
    "decided_class",
    "finite_or_none",
    "mean_ci95",
    "quality_summary",
    "rate_at_t",
    "stack_records",
    "summarize",
    "travel_summary",
    "views_to_decision",
]


def rate_at_t(true_classes: np.ndarray, probs: np.ndarray) -> np.ndarray:
    """Share of episodes whose most probable class after t views is the true one, t = 1..T.

    ``true_classes`` (N,), ``probs`` (N, T, K). Ties go to the lowest class index (``argmax``).
    """
    probs = np.asarray(probs, dtype=np.float64)
    y = np.asarray(true_classes, dtype=np.int64)
    if probs.ndim != 3 or y.shape != (probs.shape[0],):
        raise ValueError(f"rate_at_t needs probs (N, T, K) and true_classes (N,), got {probs.shape}, {y.shape}")
    if probs.shape[0] == 0:
        return np.full(probs.shape[1], np.nan)
    return np.mean(np.argmax(probs, axis=2) == y[:, None], axis=0)


def views_to_decision(probs: np.ndarray, threshold: float) -> np.ndarray:
    """First t (1-based) with class certainty max_k p(k) >= threshold, per episode; 0 if never (undecided)."""
    probs = np.asarray(probs, dtype=np.float64)
    if probs.ndim != 3:
        raise ValueError(f"views_to_decision needs probs (N, T, K), got {probs.shape}")
    reached = probs.max(axis=2) >= threshold
    first = np.argmax(reached, axis=1) + 1
    return np.where(reached.any(axis=1), first, 0)


def decided_class(probs: np.ndarray, views: np.ndarray) -> np.ndarray:
    """The most probable class at the view of the decision (``views`` from ``views_to_decision``; for an
    undecided episode, 0, the class after the first view: mask those out)."""
    probs = np.asarray(probs, dtype=np.float64)
    return np.argmax(probs[np.arange(probs.shape[0]), np.maximum(views, 1) - 1], axis=1)


def certain_on_wrong_class(true_classes: np.ndarray, probs: np.ndarray, certainty: float) -> np.ndarray:
    """Per episode: whether the class certainty reaches ``certainty`` on a wrong class at some view."""
    probs = np.asarray(probs, dtype=np.float64)
    y = np.asarray(true_classes, dtype=np.int64)
    return np.any((probs.max(axis=2) >= certainty) & (np.argmax(probs, axis=2) != y[:, None]), axis=1)


def mean_ci95(values: Sequence[float] | np.ndarray,
              bounds: tuple[float, float] | None = None) -> tuple[float, tuple[float, float] | None]:
    """Mean and the 95 % confidence interval of the mean (Student t, n-1 degrees of freedom).

    NaN mean for no values; no interval (None) for fewer than two values. ``bounds``: the range the
    values can take (e.g. views to a decision: 1 .. T_max); the interval is clipped to it, so a few
    values never give an interval outside what a mean can be (two episodes of 1 and 5 views: not
    [-9.7, 15.7]).
    """
    from scipy import stats

    x = np.asarray(values, dtype=np.float64).reshape(-1)
    if x.size == 0:
        return float("nan"), None
    m = float(x.mean())
    if x.size < 2:
        return m, None
    half = float(stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    lo, hi = m - half, m + half
    if bounds is not None:
        lo, hi = max(lo, float(bounds[0])), min(hi, float(bounds[1]))
    return m, (lo, hi)


def stack_records(records: Sequence[EpisodeRecord], n_classes: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The true classes (N,) and the class probabilities (N, T, K) of episode records of equal length."""
    if not records:
        raise ValueError("summarize needs at least one episode record")
    t_max = {r.probs.shape[0] for r in records}
    if len(t_max) != 1:
        raise ValueError(f"every episode must have the same number of views (T_max), got {sorted(t_max)}")
    probs = np.stack([r.probs for r in records])
    if n_classes is not None and probs.shape[2] != n_classes:
        raise ValueError(f"episode records have {probs.shape[2]} classes, the scenario has {n_classes}")
    return np.array([r.class_index for r in records]), probs


def summarize(records: Sequence[EpisodeRecord], threshold: float, n_classes: int) -> dict[str, Any]:
    """The summary entry of one policy setting (see docs/results/README.md for the fields)."""
    y, probs = stack_records(records, n_classes)
    views = views_to_decision(probs, threshold)
    decided = views > 0
    mean, ci = mean_ci95(views[decided], bounds=(1.0, float(probs.shape[1])))
    final_pick = decided_class(probs, views)
    out: dict[str, Any] = {
        "episodes": len(records),
        "episodes_per_class": [int(np.sum(y == k)) for k in range(n_classes)],
        "rate_at_t": _floats(rate_at_t(y, probs)),
        "rate_at_t_per_class": [_floats(rate_at_t(y[y == k], probs[y == k])) if np.any(y == k) else None
                                for k in range(n_classes)],
        "mean_views": finite_or_none(mean),
        "mean_views_ci95": [finite_or_none(ci[0]), finite_or_none(ci[1])] if ci is not None else None,
        "mean_views_undecided_as_t_max": finite_or_none(np.where(decided, views, probs.shape[1]).mean()),
        "max_views": int(views[decided].max()) if decided.any() else None,
        "undecided": int(np.sum(~decided)),
        "views_histogram": [int(np.sum(views == t)) for t in range(1, probs.shape[1] + 1)],
        "rate_at_decision": finite_or_none(np.mean(final_pick[decided] == y[decided])) if decided.any() else None,
        "episode_seconds_mean": finite_or_none(np.mean([r.seconds for r in records])),
    }
    moves = [r.moves for r in records if r.moves is not None and r.moves.shape[0] == probs.shape[1] - 1]
    if moves and len(moves) == len(records):
        mv = np.abs(np.stack(moves))  # (N, T-1, D): the move before view t = 2..T
        axes = ("azimuth", "elevation")[: mv.shape[2]]
        out["abs_move_before_t"] = {a: _floats(mv[:, :, i].mean(axis=0)) for i, a in enumerate(axes)}
        out["small_move_share"] = finite_or_none(np.mean(mv[:, :, 0] < 5.0))
    out.update(travel_summary(records, views, probs.shape[1]))
    for key, attr in (("pose_error_at_t", "pose_error"), ("pose_error_true_class_at_t", "pose_error_true_class")):
        errs = [getattr(r, attr) for r in records]
        if errs and all(e is not None for e in errs):
            e = np.stack(errs)  # (N, T, D)
            axes = ("azimuth", "elevation")[: e.shape[2]]
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN steps give NaN -> null
                out[key] = {a: _floats(np.nanmean(e[:, :, i], axis=0)) for i, a in enumerate(axes)}
    return out


def travel_summary(records: Sequence[EpisodeRecord], views: np.ndarray, t_max: int) -> dict[str, Any]:
    """``mean_travel_rad`` / ``mean_duration_s``: the mean over episodes of the joint travel (rad) and duration (s)
    of the moves until the decision (the first ``views - 1`` moves; an undecided episode: all ``T_max - 1``), when
    every record has travel (a scenario with an arm); no keys otherwise, so other summaries stay as they were."""
    if not records or any(r.travel_rad is None or r.duration_s is None for r in records):
        return {}
    n_moves = np.where(views > 0, views, t_max) - 1
    steps = np.arange(t_max - 1)[None, :] < n_moves[:, None]  # (N, T-1): the moves made until the decision
    travel = np.stack([np.asarray(r.travel_rad) for r in records])
    duration = np.stack([np.asarray(r.duration_s) for r in records])
    return {"mean_travel_rad": finite_or_none(np.mean(np.sum(travel * steps, axis=1))),
            "mean_duration_s": finite_or_none(np.mean(np.sum(duration * steps, axis=1)))}


def quality_summary(records: Sequence[EpisodeRecord], threshold: float) -> dict[str, Any]:
    """The short summary the diagnostic scripts (tools/quality) print: the rate at t (3 decimals), the mean
    views to certainty >= ``threshold`` of the decided episodes (NaN if none), the undecided episodes, the
    episodes whose first certain view is certain of a wrong class, and the number of episodes."""
    y, probs = stack_records(records)
    views = views_to_decision(probs, threshold)
    decided = views > 0
    return {"rate_at_t": rate_at_t(y, probs).round(3).tolist(),
            "mean_views": float(np.mean(views[decided])) if decided.any() else float("nan"),
            "undecided": int(np.sum(~decided)),
            "wrong_first_certain": int(np.sum(decided_class(probs, views)[decided] != y[decided])),
            "episodes": len(records)}


def finite_or_none(v: SupportsFloat) -> float | None:
    """``float(v)`` for JSON, or None when it is NaN or infinite (``summary.json`` has no NaN)."""
    f = float(v)
    return f if math.isfinite(f) else None


def _floats(a: Iterable[SupportsFloat]) -> list[float | None]:
    return [finite_or_none(v) for v in a]
