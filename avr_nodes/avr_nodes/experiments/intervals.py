"""95 % intervals for the numbers of a run: Wilson score intervals for rates, and paired intervals for the
differences between two settings that ran the same episodes (the experiment's common random numbers: the same
``(class_index, episode)`` gives both settings the same start pose and noise streams).

- ``wilson``: the Wilson score interval of k successes in n trials (``scipy.stats.binomtest``'s
  ``proportion_ci(method="wilson")``).
- ``paired_difference``: the mean difference a - b of paired per-episode values (correct at t as 0/1, travel, views)
  with a seeded paired bootstrap interval (``scipy.stats.bootstrap``, percentile) and, for 0/1 values, McNemar's exact
  p-value on the discordant pairs (``scipy.stats.binomtest``). An interval containing 0 is "no measured difference".
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from .records import EpisodeRecord
from .statistics import finite_or_none, views_to_decision

__all__ = ["BOOTSTRAP_RESAMPLES", "BOOTSTRAP_SEED", "PairedDifference", "compare_settings", "comparisons",
           "calibration", "pair_records", "paired_difference", "rate_intervals", "record_intervals", "wilson"]

#: the bins of the reliability diagram of the terminal certainty
CALIBRATION_BINS = (0.0, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99, 1.0)

#: resamples and seed of the paired bootstrap (fixed: the same records give the same interval)
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0


def wilson(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float] | None:
    """The Wilson score interval of ``successes`` of ``trials`` (None for no trials)."""
    if trials <= 0:
        return None
    if not 0 <= successes <= trials:
        raise ValueError(f"wilson: successes must lie in [0, trials={trials}], got {successes}")
    ci = stats.binomtest(int(successes), int(trials)).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def rate_intervals(correct: np.ndarray, confidence: float = 0.95) -> list[list[float] | None]:
    """Per column of a (N, T) 0/1 array of correct decisions: the Wilson interval of its rate."""
    c = np.asarray(correct, dtype=bool)
    out: list[list[float] | None] = []
    for t in range(c.shape[1]):
        ci = wilson(int(c[:, t].sum()), int(c.shape[0]), confidence)
        out.append(None if ci is None else [ci[0], ci[1]])
    return out


def record_intervals(records: Sequence[EpisodeRecord]) -> list[list[float] | None]:
    """The Wilson interval of the rate at every t of a setting's episode records."""
    probs = np.stack([r.probs for r in records])
    y = np.array([r.class_index for r in records])
    return rate_intervals(np.argmax(probs, axis=2) == y[:, None])


def calibration(records: Sequence[EpisodeRecord], threshold: float) -> dict[str, Any]:
    """Is the certainty a probability? ``wrong_at_decision``: the share of decided episodes (certainty >= the
    threshold) whose decision is wrong, with its Wilson interval, against ``1 - threshold`` (a calibrated certainty
    is wrong at most that often at the threshold); ``bins``: the reliability diagram of the terminal certainty (at
    the decision, or at T_max when undecided): per certainty bin the episode count, the mean certainty and the share
    of correct terminal decisions."""
    probs = np.stack([r.probs for r in records])
    y = np.array([r.class_index for r in records])
    views = views_to_decision(probs, threshold)
    t_end = np.where(views > 0, views, probs.shape[1]) - 1
    terminal = probs[np.arange(len(records)), t_end]
    certainty, correct = terminal.max(axis=1), terminal.argmax(axis=1) == y
    decided = views > 0
    wrong = int(np.sum(decided & ~correct))
    ci = wilson(wrong, int(decided.sum()))
    edges = np.asarray(CALIBRATION_BINS)
    index = np.clip(np.searchsorted(edges, certainty, side="right") - 1, 0, len(edges) - 2)
    bins = []
    for i in range(len(edges) - 1):
        sel = index == i
        if sel.any():
            bins.append({"low": float(edges[i]), "high": float(edges[i + 1]), "episodes": int(sel.sum()),
                         "mean_certainty": float(certainty[sel].mean()), "accuracy": float(correct[sel].mean())})
    return {"decided": int(decided.sum()), "wrong_at_decision": wrong / int(decided.sum()) if decided.any() else None,
            "wrong_at_decision_ci95": None if ci is None else [ci[0], ci[1]], "allowed_wrong": 1.0 - float(threshold),
            "bins": bins}


@dataclass(frozen=True)
class PairedDifference:
    """mean(a - b) over paired episodes, its 95 % interval, the pair count and (0/1 values) McNemar's p-value."""

    difference: float
    low: float
    high: float
    pairs: int
    p_value: float | None = None

    @property
    def measured(self) -> bool:
        """Whether the interval excludes 0 (otherwise: no measured difference)."""
        return self.low > 0.0 or self.high < 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"difference": self.difference, "ci95": [self.low, self.high], "pairs": self.pairs,
                "p_value_mcnemar": finite_or_none(self.p_value) if self.p_value is not None else None,
                "measured": self.measured}


def paired_difference(a: np.ndarray, b: np.ndarray, binary: bool = False, confidence: float = 0.95,
                      resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED) -> PairedDifference:
    """The mean of ``a - b`` over pairs with a paired percentile bootstrap interval (seeded); ``binary``: also
    McNemar's exact two-sided p-value on the discordant pairs."""
    a, b = np.asarray(a, dtype=np.float64).reshape(-1), np.asarray(b, dtype=np.float64).reshape(-1)
    if a.shape != b.shape or a.size == 0:
        raise ValueError(f"paired_difference needs two equal-length, non-empty samples, got {a.size} and {b.size}")
    d = a - b
    mean = float(d.mean())
    if np.all(d == d[0]) or d.size < 2:  # no spread: the bootstrap interval is the point itself
        low = high = mean
    else:
        res = stats.bootstrap((d,), np.mean, confidence_level=confidence, n_resamples=resamples, method="percentile",
                              rng=np.random.default_rng(seed), vectorized=True)
        low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    p = None
    if binary:
        gain, loss = int(np.sum(d > 0)), int(np.sum(d < 0))
        p = 1.0 if gain + loss == 0 else float(stats.binomtest(gain, gain + loss, 0.5).pvalue)
    return PairedDifference(mean, low, high, int(d.size), p)


def pair_records(a: Sequence[EpisodeRecord], b: Sequence[EpisodeRecord]) -> list[tuple[EpisodeRecord, EpisodeRecord]]:
    """The episodes both settings ran, matched by ``(class_index, episode)`` (their shared random streams)."""
    index = {(r.class_index, r.episode): r for r in b}
    return [(r, index[(r.class_index, r.episode)]) for r in a if (r.class_index, r.episode) in index]


def _travel_to_decision(rec: EpisodeRecord, threshold: float) -> float | None:
    if rec.travel_rad is None:
        return None
    views = int(views_to_decision(rec.probs[None], threshold)[0])
    n = (views if views > 0 else rec.probs.shape[0]) - 1
    return float(np.sum(np.asarray(rec.travel_rad)[:n]))


def _values(recs: Sequence[EpisodeRecord],
            threshold: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Per record: correct at every t (N, T), the views to the decision (undecided: T_max) and the
    travel until it (None unless every record has travel)."""
    probs = np.stack([r.probs for r in recs])
    y = np.array([r.class_index for r in recs])
    views = views_to_decision(probs, threshold)
    travel = [_travel_to_decision(r, threshold) for r in recs]
    return ((np.argmax(probs, axis=2) == y[:, None]).astype(np.float64),
            np.where(views > 0, views, probs.shape[1]).astype(np.float64),
            None if any(v is None for v in travel) else np.array(travel, dtype=np.float64))


def _by_episode(recs: Sequence[EpisodeRecord]) -> dict[tuple[int, int], list[EpisodeRecord]]:
    groups: dict[tuple[int, int], list[EpisodeRecord]] = {}
    for r in recs:
        groups.setdefault((r.class_index, r.episode), []).append(r)
    return groups


def _episode_means(groups: Mapping[tuple[int, int], Sequence[EpisodeRecord]], keys: Sequence[tuple[int, int]],
                   threshold: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
    """Per episode of ``keys``: the mean over its records (one per training base) of correct at every t, of the
    views to the decision and of the travel (None unless every record has travel); and the record counts."""
    flat = [r for k in keys for r in groups[k]]
    owner = np.repeat(np.arange(len(keys)), [len(groups[k]) for k in keys])
    counts = np.bincount(owner, minlength=len(keys)).astype(np.float64)

    def mean(v: np.ndarray) -> np.ndarray:
        out = np.zeros((len(keys),) + v.shape[1:])
        np.add.at(out, owner, v)
        return out / counts.reshape((-1,) + (1,) * (v.ndim - 1))

    correct, views, travel = _values(flat, threshold)
    return mean(correct), mean(views), None if travel is None else mean(travel), counts


def compare_settings(a: Sequence[EpisodeRecord], b: Sequence[EpisodeRecord], threshold: float) -> dict[str, Any]:
    """Paired differences a - b: the rate at every t (0/1 correct), the views to the decision (undecided counted as
    T_max) and, when both report travel, the travel until the decision (rad).

    Either side may hold several records of one ``(class_index, episode)`` (the same episode on several training
    bases): each side's mean over them is paired, so an episode counts once (``bases`` in the result, the most
    records of one episode on a side; no McNemar p-value then, the values are no longer 0/1). The difference of
    b - a is the negative of a - b."""
    ga, gb = _by_episode(a), _by_episode(b)
    keys = [k for k in ga if k in gb]
    if not keys:
        return {"pairs": 0}
    ca, va, ta, na = _episode_means(ga, keys, threshold)
    cb, vb, tb, nb = _episode_means(gb, keys, threshold)
    binary = bool(np.all(na == 1) and np.all(nb == 1))
    out: dict[str, Any] = {
        "pairs": len(keys),
        "rate_at_t": [paired_difference(ca[:, t], cb[:, t], binary=binary).to_dict()
                      for t in range(ca.shape[1])],
        "views_undecided_as_t_max": paired_difference(va, vb).to_dict(),
    }
    if not binary:
        out["bases"] = int(max(na.max(), nb.max()))
    if ta is not None and tb is not None:
        out["travel_rad"] = paired_difference(ta, tb).to_dict()
    return out


def comparisons(records: Mapping[str, Sequence[EpisodeRecord]], policies: Mapping[str, str],
                threshold: float) -> dict[str, dict[str, Any]]:
    """For every setting (name -> records; ``policies``: name -> policy) that is not a baseline: its paired
    differences against each baseline setting named ``random`` and ``info_gain`` that ran the same episodes."""
    baselines = [n for n in ("random", "info_gain") if n in records]
    out: dict[str, dict[str, Any]] = {}
    for name, recs in records.items():
        if name in baselines:
            continue
        for base in baselines:
            if policies.get(name) == policies.get(base):
                continue
            out.setdefault(name, {})[base] = compare_settings(recs, records[base], threshold)
    return out
