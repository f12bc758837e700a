"""Several experience bases per planned setting (``experiment --train-seeds 0,1,2``).

Each rl row runs once per training seed, each on its own base (``Setting.train_seed``, the scenario
key ``train_seed``; the bases' cache files are keyed by it), on the same evaluation episodes. The
summary keeps every base's entry (``base_of`` names the pooled row it belongs to) and adds, under
the row's name without the seed, the pooled entry of all their episodes with ``over_bases``: the
mean, the spread and the range over the bases of the rates and the views. The pooled Wilson interval
counts episodes; the spread over the bases is the training variance it does not hold."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from avr_nodes.core.policy import needs_experience

from .intervals import calibration, record_intervals
from .records import EpisodeRecord, EpisodeSource
from .settings import Setting
from .statistics import finite_or_none, summarize

__all__ = ["base_groups", "over_bases", "pooled_base_entries", "stamp_train_seeds", "train_seed_of"]


def train_seed_of(source: EpisodeSource, setting: Setting) -> int | None:
    """The training seed of ``setting``'s experience base as the source resolves it
    (``train_seed_of``: e.g. the scenario's seed when the setting names none), else the setting's
    own; None for a baseline."""
    resolve = getattr(source, "train_seed_of", None)
    if resolve is not None:
        seed = resolve(setting)
        return None if seed is None else int(seed)
    return setting.train_seed if needs_experience(setting.policy) else None


def stamp_train_seeds(
    source: EpisodeSource, records: Mapping[Setting, Sequence[EpisodeRecord]]
) -> dict[str, int | None]:
    """Write each setting's training seed into its records (``EpisodeRecord.train_seed``); return
    setting name -> seed."""
    out: dict[str, int | None] = {}
    for s, recs in records.items():
        seed = train_seed_of(source, s)
        for r in recs:
            r.train_seed = seed
        out[s.name] = seed
    return out


def base_groups(settings: Sequence[Setting]) -> dict[str, list[Setting]]:
    """The rl settings that differ only in their training seed, by the name of the row without it
    (groups of one are no pooled row: a single ``--train-seeds`` value is just that base)."""
    groups: dict[str, list[Setting]] = {}
    for s in settings:
        if s.policy == "rl" and s.train_seed is not None:
            groups.setdefault(dataclasses.replace(s, train_seed=None).name, []).append(s)
    return {name: g for name, g in groups.items() if len(g) > 1}


def _column(entries: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    """The entries' ``key`` (a number or a list of them, None: NaN) as rows of a 2-D array."""
    rows = []
    for e in entries:
        v = e.get(key)
        values = v if isinstance(v, list) else [v]
        rows.append([np.nan if x is None else float(x) for x in values])
    return np.array(rows, dtype=np.float64)


def _stats(values: np.ndarray) -> dict[str, list[float | None]]:
    """Per column over the bases (rows): mean, sample standard deviation (n - 1), min and max; NaN
    entries (e.g. no decided episode) are left out."""

    def col(fn: Any) -> list[float | None]:
        out = []
        for j in range(values.shape[1]):
            v = values[:, j][np.isfinite(values[:, j])]
            out.append(finite_or_none(fn(v)) if v.size else None)
        return out

    return {
        "mean": col(np.mean),
        "sd": col(lambda v: np.std(v, ddof=1) if v.size > 1 else np.nan),
        "min": col(np.min),
        "max": col(np.max),
    }


def over_bases(entries: Sequence[Mapping[str, Any]], seeds: Sequence[int]) -> dict[str, Any]:
    """The spread over the bases' summary entries (one per training seed, in ``seeds`` order)."""
    rate = _stats(_column(entries, "rate_at_t"))
    views = _stats(_column(entries, "mean_views_undecided_as_t_max"))
    return {
        "train_seeds": [int(t) for t in seeds],
        "bases": len(entries),
        **{f"rate_at_t_{k}": v for k, v in rate.items()},
        **{f"mean_views_undecided_as_t_max_{k}": v[0] for k, v in views.items()},
        "undecided": [int(e["undecided"]) for e in entries],
    }


def pooled_base_entries(
    groups: Mapping[str, Sequence[Setting]],
    records: Mapping[Setting, Sequence[EpisodeRecord]],
    entries: Mapping[str, dict[str, Any]],
    threshold: float,
    n_classes: int,
) -> dict[str, dict[str, Any]]:
    """Per group of bases (``base_groups``) whose settings all finished episodes: the pooled entry
    of all their records (the summary entry, its Wilson intervals and calibration, ``over_bases``);
    marks each base's entry with ``base_of``."""
    out: dict[str, dict[str, Any]] = {}
    for name, group in groups.items():
        if name in entries or any(s.name not in entries for s in group):
            continue
        pooled = [r for s in group for r in records[s]]
        entry = summarize(pooled, threshold, n_classes)
        entry["rate_at_t_ci95"] = record_intervals(pooled)
        entry["calibration"] = calibration(pooled, threshold)
        entry["policy"] = group[0].policy
        entry["setting"] = dataclasses.replace(group[0], train_seed=None).params()
        entry["groups"] = list(group[0].groups)
        entry["over_bases"] = over_bases(
            [entries[s.name] for s in group], [int(s.train_seed or 0) for s in group]
        )
        for s in group:
            entries[s.name]["base_of"] = name
        out[name] = entry
    return out
