"""``experiment``: reproduce the paper's tables and figures (Deinzer et al., section 6).

Runs the core episode runner directly (no ROS, no DDS) for every setting of a scenario, with the
random and information-gain baselines beside the planned (``rl``) policy, in parallel on all cores,
and writes into ``--out``:

- ``summary.json``: per policy setting the rate at t (share of episodes whose most probable class
  after t views is the true one; every episode runs T_max views), the mean number of views until the
  class certainty first reaches the threshold with its 95 % confidence interval, the number of
  undecided episodes, the configuration used and the run times (schema in ``docs/results/README.md``);
- ``tables.md``: the paper-style tables (Table 1/2 for cups, Table 3/4 for figures, Fig. 11 numbers for
  clutter);
- PNG plots: rate against t per policy, mean views against N_R (Fig. 5), rate and pose errors per
  step and background (Fig. 11).

Reproducibility: every episode draws its randomness from
``SeedSequence(seed, spawn_key=(class, episode))``, so the result does not depend on the number of
workers or the order in which they finish, and every setting sees the same start poses (common
random numbers: differences between rows are differences of the policies, not of the draws).

The harness (settings, statistics, parallel execution, output) is independent of where episodes come
from: an *episode source* (``EpisodeSource``) turns (setting, class, seed) into an ``EpisodeRecord``.
``CoreEpisodeSource`` is the real one (scenario pipeline + core episode runner).
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import functools
import importlib
import json
import logging
import math
import multiprocessing as mp
import os
import platform
import shlex
import sys
import time
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

__all__ = [
    "FORMAT_VERSION",
    "EpisodeRecord",
    "EpisodeSource",
    "Setting",
    "default_settings",
    "main",
    "mean_ci95",
    "rate_at_t",
    "run_experiment",
    "summarize",
    "views_to_decision",
    "write_outputs",
]

log = logging.getLogger("avr.experiment")

FORMAT_VERSION = 1
SCENARIOS = ("cups", "figures", "clutter")
POLICIES = ("rl", "random", "info_gain")
CUPS_THEORETICAL_MIN_VIEWS = 13.0 / 6.0  # paper 6.1.1: 5/6 * 2 + 1/6 * 3
BACKGROUNDS = ("uniform", "mild", "heavy")

# Paper grids (section 6).
PAPER_GAMMAS = (0.0, 0.5, 1.0)
PAPER_KERNEL_WIDTHS = (2.0, 5.0, 10.0, 20.0, 50.0)
PAPER_EXTREME_KERNEL_WIDTHS = (0.02, 0.05, 500.0, 1000.0)
PAPER_N_TRAIN_SWEEP = (1, 2, 5, 10, 20)
PAPER_EPISODES_PER_CLASS = 250


# ------------------------------------------------------------------------------------------------
# Settings and episode records
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Setting:
    """One row of a table: a policy and the parameters that differ from the scenario's defaults.

    ``None`` means "the scenario's value". ``groups`` names the tables/figures the row belongs to
    (it is not part of the identity: one run of a setting serves every table that shows it).
    """

    policy: str
    gamma: float | None = None
    kernel_width: float | None = None
    n_train: int | None = None
    n_components: int | None = None
    reward: str | None = None
    background: str | None = None
    groups: tuple[str, ...] = field(default=(), compare=False, hash=False)

    def __post_init__(self) -> None:
        if self.policy not in POLICIES:
            raise ValueError(f"policy must be one of {POLICIES}, got {self.policy!r}")
        if self.gamma is not None and not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"gamma must lie in [0, 1], got {self.gamma}")
        if self.kernel_width is not None and not self.kernel_width > 0.0:
            raise ValueError(f"kernel width D must be > 0, got {self.kernel_width}")
        if self.n_train is not None and self.n_train < 1:
            raise ValueError(f"N_R (training episodes per class) must be >= 1, got {self.n_train}")
        if self.n_components is not None and self.n_components < 1:
            raise ValueError(f"N_c (eigenvectors) must be >= 1, got {self.n_components}")
        if self.background is not None and self.background not in BACKGROUNDS:
            raise ValueError(f"background must be one of {BACKGROUNDS}, got {self.background!r}")

    @property
    def identity(self) -> tuple:
        """What makes two settings the same run; baselines ignore the RL-only parameters."""
        if self.policy == "rl":
            return (self.policy, self.gamma, self.kernel_width, self.n_train, self.n_components, self.reward,
                    self.background)
        return (self.policy, None, None, None, self.n_components, None, self.background)

    def params(self) -> dict[str, Any]:
        """The parameters that matter for this policy (None entries dropped)."""
        keys: tuple[str, ...] = ("gamma", "kernel_width", "n_train", "n_components", "reward", "background")
        if self.policy != "rl":
            keys = ("n_components", "background")
        return {k: getattr(self, k) for k in keys if getattr(self, k) is not None}

    @property
    def name(self) -> str:
        """``rl`` for the scenario's own setting; ``rl(gamma=0,D=10,...)`` when parameters are set."""
        short = {"gamma": "gamma", "kernel_width": "D", "n_train": "N_R", "n_components": "N_c",
                 "reward": "reward", "background": "bg"}
        parts = [f"{short[k]}={_fmt_num(v)}" for k, v in self.params().items()]
        return self.policy + (f"({','.join(parts)})" if parts else "")

    def with_groups(self, *groups: str) -> Setting:
        return dataclasses.replace(self, groups=tuple(dict.fromkeys(self.groups + groups)))


def _fmt_num(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


@dataclass
class EpisodeRecord:
    """What the statistics need from one evaluation episode.

    ``probs[t-1]`` are the class probabilities (Eq. 16) after t fused views, shape (T, K); an
    episode always has T = T_max rows. ``pose_error[t-1]`` is the absolute error (degrees, per axis;
    azimuth wrapped to [0, 180]) of the pose estimate of the true class after t views, or None.
    """

    class_index: int
    episode: int
    probs: np.ndarray
    pose_error: np.ndarray | None = None
    seconds: float = 0.0
    moves: np.ndarray | None = None
    pose_error_true_class: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.probs = np.asarray(self.probs, dtype=np.float64)
        if self.probs.ndim != 2:
            raise ValueError(f"EpisodeRecord.probs must have shape (T, K), got {self.probs.shape}")
        t = self.probs.shape[0]
        if self.pose_error is not None:
            self.pose_error = np.asarray(self.pose_error, dtype=np.float64).reshape(t, -1)
        if self.pose_error_true_class is not None:
            self.pose_error_true_class = np.asarray(self.pose_error_true_class, dtype=np.float64).reshape(t, -1)


class EpisodeSource(Protocol):
    """Where episodes come from. Built once per worker process from a picklable spec."""

    class_names: tuple[str, ...]
    t_max: int
    threshold: float
    pose_dims: int

    def config(self) -> dict[str, Any]: ...

    def prepare(self, setting: Setting) -> None: ...

    def run(self, setting: Setting, class_index: int, episode: int, seed: np.random.SeedSequence) -> EpisodeRecord: ...


# ------------------------------------------------------------------------------------------------
# Statistics
# ------------------------------------------------------------------------------------------------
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


def mean_ci95(values: Sequence[float] | np.ndarray) -> tuple[float, tuple[float, float] | None]:
    """Mean and the 95 % confidence interval of the mean (Student t, n-1 degrees of freedom).

    NaN mean for no values; no interval (None) for fewer than two values.
    """
    from scipy import stats

    x = np.asarray(values, dtype=np.float64).reshape(-1)
    if x.size == 0:
        return float("nan"), None
    m = float(x.mean())
    if x.size < 2:
        return m, None
    half = float(stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return m, (m - half, m + half)


def summarize(records: Sequence[EpisodeRecord], threshold: float, n_classes: int) -> dict[str, Any]:
    """The summary entry of one policy setting (see docs/results/README.md for the fields)."""
    if not records:
        raise ValueError("summarize needs at least one episode record")
    t_max = {r.probs.shape[0] for r in records}
    if len(t_max) != 1:
        raise ValueError(f"every episode must have the same number of views (T_max), got {sorted(t_max)}")
    probs = np.stack([r.probs for r in records])
    if probs.shape[2] != n_classes:
        raise ValueError(f"episode records have {probs.shape[2]} classes, the scenario has {n_classes}")
    y = np.array([r.class_index for r in records])
    views = views_to_decision(probs, threshold)
    decided = views > 0
    mean, ci = mean_ci95(views[decided])
    final_pick = np.argmax(probs[np.arange(len(records)), np.maximum(views, 1) - 1], axis=1)
    out: dict[str, Any] = {
        "episodes": len(records),
        "episodes_per_class": [int(np.sum(y == k)) for k in range(n_classes)],
        "rate_at_t": _floats(rate_at_t(y, probs)),
        "rate_at_t_per_class": [_floats(rate_at_t(y[y == k], probs[y == k])) if np.any(y == k) else None
                                for k in range(n_classes)],
        "mean_views": _float(mean),
        "mean_views_ci95": [_float(ci[0]), _float(ci[1])] if ci is not None else None,
        "mean_views_undecided_as_t_max": _float(np.where(decided, views, probs.shape[1]).mean()),
        "max_views": int(views[decided].max()) if decided.any() else None,
        "undecided": int(np.sum(~decided)),
        "views_histogram": [int(np.sum(views == t)) for t in range(1, probs.shape[1] + 1)],
        "rate_at_decision": _float(np.mean(final_pick[decided] == y[decided])) if decided.any() else None,
        "episode_seconds_mean": _float(np.mean([r.seconds for r in records])),
    }
    moves = [r.moves for r in records if r.moves is not None and r.moves.shape[0] == probs.shape[1] - 1]
    if moves and len(moves) == len(records):
        mv = np.abs(np.stack(moves))  # (N, T-1, D): the move before view t = 2..T
        axes = ("azimuth", "elevation")[: mv.shape[2]]
        out["abs_move_before_t"] = {a: _floats(mv[:, :, i].mean(axis=0)) for i, a in enumerate(axes)}
        out["small_move_share"] = _float(np.mean(mv[:, :, 0] < 5.0))
    for key, attr in (("pose_error_at_t", "pose_error"), ("pose_error_true_class_at_t", "pose_error_true_class")):
        errs = [getattr(r, attr) for r in records]
        if errs and all(e is not None for e in errs):
            e = np.stack(errs)  # (N, T, D)
            axes = ("azimuth", "elevation")[: e.shape[2]]
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN steps give NaN -> null
                out[key] = {a: _floats(np.nanmean(e[:, :, i], axis=0)) for i, a in enumerate(axes)}
    return out


def _float(v: Any) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _floats(a: Iterable[Any]) -> list[float | None]:
    return [_float(v) for v in a]


# ------------------------------------------------------------------------------------------------
# Setting grids per scenario (paper section 6)
# ------------------------------------------------------------------------------------------------
def default_settings(scenario: str, *, full: bool = False, policies: Sequence[str] = POLICIES,
                     gammas: Sequence[float] | None = None, kernel_widths: Sequence[float] | None = None,
                     n_train: Sequence[int] | None = None, n_components: Sequence[int] | None = None,
                     backgrounds: Sequence[str] | None = None) -> list[Setting]:
    """The rows to run. Without ``full`` and without grids: the scenario's own rl setting and the
    baselines (the quick default). ``full``: the paper's grids for the scenario. Explicit grids
    (gammas, kernel widths, N_R, N_c) override the paper's."""
    if scenario not in SCENARIOS:
        raise ValueError(f"scenario must be one of {SCENARIOS}, got {scenario!r}")
    for p in policies:
        if p not in POLICIES:
            raise ValueError(f"--policies entries must be among {POLICIES}, got {p!r}")
    out: list[Setting] = []
    rl = "rl" in policies
    baselines = [p for p in policies if p != "rl"]
    sweep = full or any(g is not None for g in (gammas, kernel_widths, n_train, n_components))

    if scenario == "cups":
        if rl and sweep:
            gs = tuple(gammas) if gammas is not None else PAPER_GAMMAS
            ds = tuple(kernel_widths) if kernel_widths is not None else PAPER_KERNEL_WIDTHS
            for g in gs:
                for d in ds:
                    out.append(Setting("rl", gamma=g, kernel_width=d).with_groups("table1"))
            if full and kernel_widths is None:
                for d in PAPER_EXTREME_KERNEL_WIDTHS:
                    out.append(Setting("rl", gamma=0.0, kernel_width=d).with_groups("table2"))
            if n_train is not None:
                for nr in n_train:
                    for g in gs:
                        for d in ds:
                            out.append(Setting("rl", gamma=g, kernel_width=d, n_train=int(nr)).with_groups("fig5"))
        elif rl:
            out.append(Setting("rl").with_groups("table1"))
        out += [Setting(p).with_groups("table1", "table2") for p in baselines]
    elif scenario == "figures":
        ncs = tuple(n_components) if n_components is not None else ((5, 20) if full else (None,))
        for nc in ncs:
            nc_ = None if nc is None else int(nc)
            if rl and sweep:
                gs = tuple(gammas) if gammas is not None else PAPER_GAMMAS
                ds = tuple(kernel_widths) if kernel_widths is not None else PAPER_KERNEL_WIDTHS
                for g in gs:
                    for d in ds:
                        out.append(Setting("rl", gamma=g, kernel_width=d, n_components=nc_,
                                           reward="class_certainty").with_groups("table3"))
                if full:
                    for d in (10.0, 20.0):
                        out.append(Setting("rl", gamma=0.0, kernel_width=d, n_components=nc_,
                                           reward="entropy").with_groups("table4"))
            elif rl:
                out.append(Setting("rl", n_components=nc_).with_groups("table3"))
            out += [Setting(p, n_components=nc_).with_groups("table3", "table4") for p in baselines]
    else:  # clutter
        bgs = tuple(backgrounds) if backgrounds is not None else BACKGROUNDS
        for bg in bgs:
            if rl and sweep:
                cgs: tuple[float | None, ...] = tuple(gammas) if gammas is not None else (None,)
                cds: tuple[float | None, ...] = tuple(kernel_widths) if kernel_widths is not None else (None,)
                for cg in cgs:
                    for cd in cds:
                        out.append(Setting("rl", gamma=cg, kernel_width=cd, background=bg).with_groups("fig11"))
            elif rl:
                out.append(Setting("rl", background=bg).with_groups("fig11"))
            out += [Setting(p, background=bg).with_groups("fig11") for p in baselines]
    return dedupe_settings(out)


def dedupe_settings(settings: Iterable[Setting]) -> list[Setting]:
    """One entry per identity, keeping the first order and merging the groups."""
    by_id: dict[tuple, Setting] = {}
    for s in settings:
        if s.identity in by_id:
            by_id[s.identity] = by_id[s.identity].with_groups(*s.groups)
        else:
            by_id[s.identity] = s
    return list(by_id.values())


# ------------------------------------------------------------------------------------------------
# Parallel execution
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SourceSpec:
    """A picklable recipe for an episode source: ``"module:callable"`` and JSON-able keyword arguments."""

    target: str
    kwargs: dict[str, Any] = field(default_factory=dict)

    def build(self) -> EpisodeSource:
        module, _, attr = self.target.partition(":")
        if not module or not attr:
            raise ValueError(f"source target must be 'module:callable', got {self.target!r}")
        fn = getattr(importlib.import_module(module), attr)
        return fn(**self.kwargs)


def episode_seed(seed: int, class_index: int, episode: int) -> np.random.SeedSequence:
    """The randomness of one evaluation episode: independent of workers, order and setting."""
    return np.random.SeedSequence(entropy=int(seed), spawn_key=(int(class_index), int(episode)))


_WORKER: dict[str, Any] = {}
_BLOCK = 8  # episodes per setting run back to back (the task order of run_episodes; the worker chunk size)


def _worker_init(spec: SourceSpec, log_level: int) -> None:
    logging.basicConfig(level=log_level, format="%(levelname)s %(name)s: %(message)s")
    _limit_threads()
    _WORKER["source"] = spec.build()


_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _limit_threads() -> None:
    # One process per core: BLAS threads inside each would oversubscribe the cores.
    with contextlib.suppress(Exception):
        from threadpoolctl import threadpool_limits  # type: ignore[import-not-found]

        threadpool_limits(1)


@contextlib.contextmanager
def _single_threaded_children() -> Any:
    """Spawned workers read the BLAS thread variables when they import numpy: set them for the spawn."""
    saved = {v: os.environ.get(v) for v in _THREAD_VARS}
    for v in _THREAD_VARS:
        os.environ[v] = "1"
    try:
        yield
    finally:
        for v, old in saved.items():
            if old is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = old


def _worker_run(task: tuple[int, Setting, int, int, int]) -> tuple[int, EpisodeRecord]:
    index, setting, class_index, episode, seed = task
    source: EpisodeSource = _WORKER["source"]
    t0 = time.perf_counter()
    rec = source.run(setting, class_index, episode, episode_seed(seed, class_index, episode))
    rec.seconds = time.perf_counter() - t0
    return index, rec


def run_episodes(spec: SourceSpec, source: EpisodeSource, settings: Sequence[Setting], episodes_per_class: int,
                 seed: int, workers: int, progress: bool = True,
                 start_method: str = "spawn") -> dict[Setting, list[EpisodeRecord]]:
    """Run every (setting, class, episode) and return the records per setting, in a fixed order.

    ``workers`` >= 1: a pool of that many processes (``start_method`` 'spawn' or 'forkserver'), each
    building its own source from ``spec`` and running with one BLAS thread, so 1 and 2 workers compute
    bit-identically (BLAS reductions with more threads round differently, and a different rounding can
    flip a decision). ``workers`` = 0 runs in this process with ``source`` (debugging; its BLAS thread
    count is this process's, so its results may differ in the last bits).
    """
    from tqdm import tqdm

    if episodes_per_class < 1:
        raise ValueError(f"--episodes-per-class must be >= 1, got {episodes_per_class}")
    k = len(source.class_names)
    # Task order (the records are put back per setting below, so it changes no result): per class, blocks of
    # ``_BLOCK`` episodes, and in a block every setting runs its episodes one after the other. A chunk (one
    # setting, consecutive episodes) then keeps that setting's stored states warm in the cache, and the
    # settings of a block share their start poses and first images (common random numbers), which a
    # deterministic renderer draws once per worker (``_MemoRender``).
    triples = [(s, c, e) for c in range(k) for b in range(0, episodes_per_class, _BLOCK) for s in settings
               for e in range(b, min(b + _BLOCK, episodes_per_class))]
    tasks = [(i, s, c, e, int(seed)) for i, (s, c, e) in enumerate(triples)]
    results: list[EpisodeRecord | None] = [None] * len(tasks)
    bar = tqdm(total=len(tasks), desc="episodes", unit="ep", disable=not progress, smoothing=0.05)
    try:
        if workers <= 0:
            for task in tasks:
                i, s, c, e, sd = task
                t0 = time.perf_counter()
                rec = source.run(s, c, e, episode_seed(sd, c, e))
                rec.seconds = time.perf_counter() - t0
                results[i] = rec
                bar.update(1)
        else:
            if start_method not in ("spawn", "forkserver"):
                raise ValueError(f"start_method must be 'spawn' or 'forkserver', got {start_method!r}")
            ctx = mp.get_context(start_method)
            # Chunks keep the scheduling overhead small; interleaving settings balances the load.
            chunk = max(1, min(_BLOCK, len(tasks) // (workers * 16)))
            with _single_threaded_children():
                pool = ctx.Pool(workers, initializer=_worker_init, initargs=(spec, log.getEffectiveLevel()))
            with pool:
                for i, rec in pool.imap_unordered(_worker_run, tasks, chunksize=chunk):
                    results[i] = rec
                    bar.update(1)
    finally:
        bar.close()
    out: dict[Setting, list[EpisodeRecord]] = {s: [] for s in settings}
    for (_, s, _, _, _), maybe in zip(tasks, results):
        assert maybe is not None
        out[s].append(maybe)
    return out


# ------------------------------------------------------------------------------------------------
# The experiment
# ------------------------------------------------------------------------------------------------
def run_experiment(spec: SourceSpec, settings: Sequence[Setting], episodes_per_class: int, seed: int,
                   workers: int = 2, progress: bool = True, scenario: str = "",
                   command: str | None = None) -> dict[str, Any]:
    """Prepare (model, training) every setting, run the evaluation episodes, return the summary dict."""
    from tqdm import tqdm

    t_start = time.perf_counter()
    settings = dedupe_settings(settings)
    source = spec.build()
    # Settings that the source resolves to the same run (e.g. N_R given explicitly at its scenario
    # value) are run once and reported under every name.
    canonical = getattr(source, "canonical", None)
    first: dict[Any, Setting] = {}
    same_as: dict[Setting, Setting] = {}
    for s in settings:
        key = canonical(s) if canonical is not None else s.identity
        same_as[s] = first.setdefault(key, s)
    unique = list(first.values())
    prepare_times: dict[str, float] = {}
    for s in tqdm(unique, desc="prepare (model, training)", unit="setting", disable=not progress):
        t0 = time.perf_counter()
        source.prepare(s)
        prepare_times[s.name] = time.perf_counter() - t0
    t_prepared = time.perf_counter()
    ran = run_episodes(spec, source, unique, episodes_per_class, seed, workers, progress)
    t_done = time.perf_counter()
    records = {s: ran[same_as[s]] for s in settings}
    prepare_times.update({s.name: prepare_times[same_as[s].name] for s in settings})

    policies: dict[str, Any] = {}
    for s in settings:
        entry = summarize(records[s], source.threshold, len(source.class_names))
        entry["policy"] = s.policy
        entry["setting"] = s.params()
        entry["groups"] = list(s.groups)
        entry["prepare_seconds"] = prepare_times[s.name]
        entry["evaluate_cpu_seconds"] = float(sum(r.seconds for r in records[s]))
        policies[s.name] = entry
    # Clutter: the same policy setting on several backgrounds is also pooled under its name without
    # the background (e.g. "rl", "random"), unless a setting of that name exists.
    pooled: dict[str, list[Setting]] = {}
    for s in settings:
        if s.background is not None:
            pooled.setdefault(dataclasses.replace(s, background=None).name, []).append(s)
    for name, group in pooled.items():
        if len(group) > 1 and name not in policies:
            entry = summarize([r for s in group for r in records[s]], source.threshold, len(source.class_names))
            params = dataclasses.replace(group[0], background=None).params()
            entry.update(policy=group[0].policy, setting={**params, "background": "pooled"}, groups=["pooled"])
            policies[name] = entry

    summary: dict[str, Any] = {
        "format_version": FORMAT_VERSION,
        "scenario": scenario,
        "seed": int(seed),
        "episodes_per_class": int(episodes_per_class),
        "paper_episodes_per_class": PAPER_EPISODES_PER_CLASS,
        "class_names": list(source.class_names),
        "t_max": int(source.t_max),
        "certainty_threshold": float(source.threshold),
        "config": source.config(),
        "settings": [{"name": s.name, "policy": s.policy, **s.params(), "groups": list(s.groups)} for s in settings],
        "policies": policies,
        "run_time_seconds": {
            "total": t_done - t_start,
            "prepare": t_prepared - t_start,
            "evaluate": t_done - t_prepared,
        },
        "workers": int(workers),
        "machine": {"cpu_count": os.cpu_count(), "python": platform.python_version(),
                    "platform": platform.platform()},
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "command": command,
    }
    if scenario == "cups":
        summary["theoretical_min_views"] = CUPS_THEORETICAL_MIN_VIEWS
    return summary


# ------------------------------------------------------------------------------------------------
# Output: JSON, Markdown tables, plots
# ------------------------------------------------------------------------------------------------
def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100.0 * v:.1f}"


def _views_cell(entry: dict[str, Any]) -> str:
    m = entry.get("mean_views")
    if m is None:
        return "-"
    ci = entry.get("mean_views_ci95")
    return f"{m:.2f}" + (f" [{ci[0]:.2f}, {ci[1]:.2f}]" if ci else "")


def _row_label(entry: dict[str, Any], drop: Sequence[str] = ()) -> str:
    names = {"random": "Unplanned (random)", "info_gain": "Information gain"}
    if entry["policy"] in names:
        label = names[entry["policy"]]
        extra = {k: v for k, v in entry["setting"].items() if k not in drop}
        return label + (" " + ", ".join(f"{k}={_fmt_num(v)}" for k, v in extra.items()) if extra else "")
    short = {"gamma": "γ", "kernel_width": "D", "n_train": "N_R", "n_components": "N_c", "reward": "reward",
             "background": "background"}
    parts = [f"{short[k]}={_fmt_num(v)}" for k, v in entry["setting"].items() if k not in drop]
    return "planned (rl)" + (" " + ", ".join(parts) if parts else " (scenario defaults)")


def markdown_tables(summary: dict[str, Any]) -> str:
    """Paper-style tables of a summary: rate [%] after t views, mean views with 95 % CI, undecided."""
    t_max = summary["t_max"]
    pols = summary["policies"]
    lines = [f"# Results: scenario `{summary['scenario']}`", ""]
    lines.append(f"Seed {summary['seed']}, {summary['episodes_per_class']} evaluation episodes per class and setting "
                 f"(paper: {summary['paper_episodes_per_class']}), classes {', '.join(summary['class_names'])}, "
                 f"T_max = {t_max}, certainty threshold {summary['certainty_threshold']}. "
                 f"Run time {summary['run_time_seconds']['total']:.0f} s on {summary['workers']} worker(s) "
                 f"(prepare {summary['run_time_seconds']['prepare']:.0f} s, "
                 f"evaluate {summary['run_time_seconds']['evaluate']:.0f} s).")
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
    groups = _groups(pols)
    head = "| setting | " + " | ".join(f"t={t}" for t in range(1, t_max + 1)) + " | μ_VP [95 % CI] | undecided | n |"
    sep = "|---|" + "---:|" * t_max + "---|---:|---:|"
    for g in [g for g in titles if g in groups]:
        names = groups[g]
        # baselines first, like the paper's "Unplanned" row
        names = sorted(names, key=lambda n: (pols[n]["policy"] == "rl", names.index(n)))
        lines += [f"## {titles[g]}", "", head, sep]
        for n in names:
            e = pols[n]
            cells = [_pct(v) for v in e["rate_at_t"]]
            lines.append(f"| {_row_label(e)} | " + " | ".join(cells) + f" | {_views_cell(e)} | {e['undecided']} | "
                         f"{e['episodes']} |")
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
        for n in [best] + [n for n in pols if pols[n]["policy"] != "rl" and n in _comparable(pols, best)]:
            e = pols[n]
            lines.append(f"| {_row_label(e)} | " + " | ".join(_pct(v) for v in e["rate_at_t"]) +
                         f" | {_views_cell(e)} | {e['undecided']} | {e['episodes']} |")
        lines.append("")
    return "\n".join(lines) + "\n"


def _groups(pols: dict[str, Any]) -> dict[str, list[str]]:
    """Table/figure group -> policy names, in summary order; groups without a planned row are dropped
    (the baselines belong to every table, but a table of baselines alone repeats another one)."""
    groups: dict[str, list[str]] = {}
    for name, e in pols.items():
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
            out.append(f"| {_row_label(pols[n])} | {axis} | " +
                       " | ".join("-" if v is None else f"{v:.1f}" for v in vals) + " |")
    return out + [""]


def _fig5_table(summary: dict[str, Any], names: Sequence[str]) -> list[str]:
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
        e["setting"].get(k) == ref.get(k) for k in ("n_components", "background"))]


def best_planned(summary: dict[str, Any]) -> str | None:
    """The rl setting with the highest rate at t=2 (then t=3, then the fewest mean views)."""
    cands = [n for n, e in summary["policies"].items() if e["policy"] == "rl" and "pooled" not in e.get("groups", [])]
    if not cands:
        return None

    def key(n: str) -> tuple:
        r = summary["policies"][n]["rate_at_t"]
        mv = summary["policies"][n]["mean_views"]
        return (-(r[1] or 0.0) if len(r) > 1 else 0.0, -(r[2] or 0.0) if len(r) > 2 else 0.0,
                mv if mv is not None else math.inf)

    return min(cands, key=key)


def write_plots(summary: dict[str, Any], out: Path) -> list[Path]:
    """PNG plots (matplotlib Agg): rate vs t per group, Fig. 5 (views vs N_R), Fig. 11 (clutter)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pols = summary["policies"]
    t = np.arange(1, summary["t_max"] + 1)
    written: list[Path] = []
    groups = _groups(pols)
    scen = summary["scenario"] or "experiment"
    for g, names in groups.items():
        if g in ("fig5", "pooled"):
            continue
        if g == "fig11":
            written.append(_plot_fig11(summary, names, out, plt))
            continue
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
            label = _row_label(e) if not (many and e["policy"] == "rl") else None
            ax.plot(t, 100.0 * np.array([np.nan if v is None else v for v in e["rate_at_t"]]), label=label, **style)
        if many:
            best = best_planned({**summary, "policies": {n: pols[n] for n in rl_names}})
            if best:
                ax.plot(t, 100.0 * np.array([np.nan if v is None else v for v in pols[best]["rate_at_t"]]),
                        color="tab:blue", lw=2.5, marker="o", label=f"best planned: {_row_label(pols[best])}")
            ax.plot([], [], color="grey", lw=0.8, label=f"other planned settings ({len(rl_names) - 1})")
        ax.set_xlabel("views t")
        ax.set_ylabel("classification rate [%]")
        ax.set_title(f"{scen}: rate after t views ({g})")
        ax.set_xticks(t)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
        fig.tight_layout()
        path = out / f"{scen}_{g}_rate.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    if "fig5" in groups:
        written.append(_plot_fig5(summary, groups["fig5"], out, plt))
    return written


def fig5_series(summary: dict[str, Any], names: Sequence[str],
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


def _plot_fig5(summary: dict[str, Any], names: Sequence[str], out: Path, plt: Any) -> Path:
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
    fig.suptitle(f"{summary['scenario']}: Fig. 5, views against training")
    fig.tight_layout()
    path = out / f"{summary['scenario']}_fig5_views_vs_nr.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _plot_fig11(summary: dict[str, Any], names: Sequence[str], out: Path, plt: Any) -> Path:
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
            axes[0, j].plot(t, 100.0 * np.array([np.nan if v is None else v for v in e["rate_at_t"]]),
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
    fig.suptitle(f"{summary['scenario']}: Fig. 11, planned against random")
    fig.tight_layout()
    path = out / f"{summary['scenario']}_fig11.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_outputs(summary: dict[str, Any], out: Path, plots: bool = True) -> list[Path]:
    """Write summary.json, tables.md and the plots into ``out`` (created); return the paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "summary.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(summary, indent=1, allow_nan=False) + "\n")
    tmp.replace(path)
    tables = out / "tables.md"
    tables.write_text(markdown_tables(summary))
    written = [path, tables]
    if plots:
        written += write_plots(summary, out)
    return written


# ------------------------------------------------------------------------------------------------
# Episode sources on the core episode runner
# ------------------------------------------------------------------------------------------------
@dataclass
class EpisodeParts:
    """What ``core.episode.run_episode`` needs for one setting (built once per worker and reused).

    ``env`` and ``filter`` are reseeded per episode through their ``rng`` attribute (both core classes
    keep their Generator there); ``reseed`` lists further objects with an ``rng`` attribute to reseed
    (e.g. a renderer that draws image noise).
    """

    env: Any
    observation_model: Any
    filter: Any
    policy: Any
    termination: Any
    reseed: tuple[Any, ...] = ()


def _pose_error(est: np.ndarray, truth: np.ndarray) -> np.ndarray:
    d = np.abs(np.asarray(est, dtype=np.float64).reshape(-1) - np.asarray(truth, dtype=np.float64).reshape(-1))
    d[0] = np.minimum(np.mod(d[0], 360.0), 360.0 - np.mod(d[0], 360.0))
    return d


def record_from_result(result: Any, episode: int, t_max: int) -> EpisodeRecord:
    """An ``EpisodeRecord`` from a ``core.episode.EpisodeResult`` run to T_max.

    ``pose_error``: the error of the pose estimate the system reports (the most probable class's,
    ``StepRecord.pose_estimate``) against the reached pose. ``pose_error_true_class``: that of the
    true class's estimate (``core.fusion.pose_estimates``; needs belief snapshots; NaN once the true
    class has no particles left).
    """
    from .core.fusion import pose_estimates

    steps = list(result.steps)
    if len(steps) != t_max:
        raise RuntimeError(f"episode ran {len(steps)} views, expected T_max = {t_max} (run_to_t_max must be set)")
    c = int(result.class_index)
    probs = np.stack([np.asarray(st.class_probabilities, dtype=np.float64) for st in steps])
    probs = probs / probs.sum(axis=1, keepdims=True)
    err = np.stack([_pose_error(st.pose_estimate, st.true_pose) for st in steps])
    err_true = None
    if all(st.belief is not None for st in steps):
        err_true = np.stack([_pose_error(pose_estimates(st.belief)[c], st.true_pose) for st in steps])
    moves = np.array([np.asarray(st.action, dtype=np.float64) for st in steps[1:]]).reshape(len(steps) - 1, -1)
    return EpisodeRecord(c, int(episode), probs, pose_error=err, moves=moves, pose_error_true_class=err_true)


class CoreEpisodeSource:
    """Episodes from ``core.episode.run_episode``; subclasses say how to build the parts of a setting.

    Per episode the ``SeedSequence`` is split into four streams: start pose, environment (motion and
    image noise), particle filter, policy.
    """

    class_names: tuple[str, ...] = ()
    t_max: int = 0
    threshold: float = 0.9
    pose_dims: int = 1
    space: Any = None

    def __init__(self) -> None:
        self._parts: dict[tuple, EpisodeParts] = {}

    # -- for subclasses
    def build_parts(self, setting: Setting) -> EpisodeParts:
        raise NotImplementedError

    def config(self) -> dict[str, Any]:
        return {}

    def prepare(self, setting: Setting) -> None:
        self.parts(setting)

    # -- the runner
    def parts(self, setting: Setting) -> EpisodeParts:
        key = setting.identity
        if key not in self._parts:
            self._parts[key] = self.build_parts(setting)
        return self._parts[key]

    def start_pose(self, rng: np.random.Generator) -> np.ndarray:
        from .core.training import random_start_pose

        return random_start_pose(self.space, rng)

    def run(self, setting: Setting, class_index: int, episode: int, seed: np.random.SeedSequence) -> EpisodeRecord:
        from .core.episode import run_episode

        parts = self.parts(setting)
        s_start, s_env, s_filter, s_policy, *s_extra = seed.spawn(4 + len(parts.reseed))
        start = self.start_pose(np.random.default_rng(s_start))
        parts.env.rng = np.random.default_rng(s_env)
        parts.filter.rng = np.random.default_rng(s_filter)
        for obj, ss in zip(parts.reseed, s_extra):
            obj.rng = np.random.default_rng(ss)
        result = run_episode(parts.env, parts.observation_model, parts.filter, parts.policy, parts.termination,
                             class_index, start, np.random.default_rng(s_policy), run_to_t_max=True,
                             keep_beliefs=True)
        return record_from_result(result, episode, self.t_max)


#: Setting fields -> scenario parameters (core.scenario.Scenario).
SCENARIO_KEYS = {"gamma": "gamma", "kernel_width": "kernel_width_d", "n_train": "n_train_episodes",
                 "n_components": "n_components", "reward": "reward", "background": "background"}


class PipelineEpisodeSource(CoreEpisodeSource):
    """The scenario pipeline (``core.scenario.Scenario`` / ``Pipeline``): each setting is the scenario with
    its parameters replaced (``Scenario.replace``); model and experience bases come from the pipeline's
    cache (built in the main process by ``prepare``). Renderers, models and observation models are shared
    between the settings' pipelines when their settings agree. Evaluation uses the ``views`` environment
    (model-view renderer with the scenario's motion noise, image noise, background and object shift).
    """

    def __init__(self, scenario: str, overrides: dict[str, Any] | None = None, cache_dir: str | None = None) -> None:
        from .core.scenario import Scenario

        super().__init__()
        base = Scenario.load(scenario)
        self.overrides = dict(overrides or {})
        try:
            self.scenario = base.replace(**self.overrides) if self.overrides else base
        except (TypeError, ValueError) as exc:
            raise ValueError(f"--set: {exc}") from exc
        self.cache_dir = cache_dir
        self.space = self.scenario.space
        self.t_max = int(self.scenario.t_max)
        self.threshold = float(self.scenario.certainty_threshold)
        self.pose_dims = int(self.scenario.dims)
        self._pool: dict[str, dict[Any, Any]] = {"renderer": {}, "model": {}, "obs": {}}
        self._pipelines: dict[tuple, Any] = {}
        self._memo: dict[int, _MemoRender] = {}
        self.class_names = tuple(self._pipeline(Setting("random")).class_names)

    def config(self) -> dict[str, Any]:
        return {"scenario": self.scenario.name, "parameters": self.scenario.to_params(),
                "overrides": self.overrides, "environment": "views",
                "setting_to_parameter": dict(SCENARIO_KEYS)}

    def canonical(self, setting: Setting) -> tuple:
        """Settings with the same policy and resolved scenario parameters are the same run."""
        params = self.scenario_for(setting).to_params()
        if setting.policy != "rl":  # learning parameters do not change a baseline
            for k in ("gamma", "kernel_width_d", "n_train_episodes", "reward", "action_cost"):
                params.pop(k, None)
        return (setting.policy, tuple(sorted(params.items())))

    def scenario_for(self, setting: Setting) -> Any:
        changes = {SCENARIO_KEYS[k]: v for k, v in setting.params().items()}
        return self.scenario.replace(**changes) if changes else self.scenario

    def _pipeline(self, setting: Setting) -> Any:
        sc = self.scenario_for(setting)
        key = tuple(sorted(sc.to_params().items()))
        if key not in self._pipelines:
            self._pipelines[key] = _SharedPipeline(sc, self._pool, cache_dir=self.cache_dir, progress=False)
        return self._pipelines[key]

    def prepare(self, setting: Setting) -> None:
        """Build (or load) the model and, for rl, the experience base, so the workers only load them."""
        pipe = self._pipeline(setting)
        pipe.observation_model()
        if setting.policy == "rl":
            pipe.experience()

    def build_parts(self, setting: Setting) -> EpisodeParts:
        pipe = self._pipeline(setting)
        sc = pipe.scenario
        env = pipe.make_environment("views", 0)
        policy = pipe.make_policy(setting.policy, **({"kernel_width": sc.kernel_width_d}
                                                     if setting.policy == "rl" else {}))
        renderer = pipe.renderer(sc.background, sc.object_shift_px)
        if _MemoRender.applies(renderer) and getattr(env, "render_fn", None) == renderer.render:
            key = id(renderer)
            if key not in self._memo:
                self._memo[key] = _MemoRender(renderer.render)
            env.render_fn = self._memo[key]
        return EpisodeParts(env, pipe.observation_model(), pipe.make_filter(0), policy, pipe.termination(),
                            reseed=(renderer,))  # ModelViewRenderer.rng: noise and object shifts


class _MemoRender:
    """The last ``size`` images of a deterministic renderer by (class, exact pose): every setting's episode
    (class c, episode e) starts at the same pose (common random numbers), so its first image is drawn once
    per worker, not once per setting. Only exact pose matches hit (later views follow each policy's own
    moves), and only for a renderer without randomness (no object shift, no image noise; the environment's
    own image noise is added after this): the images are the renderer's own bytes, nothing is approximated."""

    def __init__(self, render: Callable[[str, np.ndarray], np.ndarray], size: int = 64) -> None:
        self.render = render
        self._cached = functools.lru_cache(maxsize=int(size))(self._draw)

    def _draw(self, class_name: str, pose: bytes) -> np.ndarray:
        return np.array(self.render(class_name, np.frombuffer(pose, dtype=np.float64).copy()))

    @property
    def hits(self) -> int:
        return self._cached.cache_info().hits

    @property
    def misses(self) -> int:
        return self._cached.cache_info().misses

    @staticmethod
    def applies(renderer: Any) -> bool:
        return (float(getattr(renderer, "max_shift", 1.0)) == 0.0
                and float(getattr(renderer, "image_noise_sigma", 1.0)) == 0.0)

    def __call__(self, class_name: str, pose: np.ndarray) -> np.ndarray:
        return self._cached(str(class_name), np.asarray(pose, dtype=np.float64).tobytes()).copy()


@functools.lru_cache(maxsize=1)
def _shared_pipeline_class() -> type:
    from .assembly import Pipeline

    class SharedPipeline(Pipeline):
        """A Pipeline whose renderers, models and observation models come from a pool shared by the
        pipelines of one experiment (the settings differ in learning parameters, not in the views)."""

        def __init__(self, scenario: Any, pool: dict[str, dict[Any, Any]], **kwargs: Any) -> None:
            super().__init__(scenario, **kwargs)
            self._pool = pool

        def _render_key(self, background: str, object_shift_px: float) -> str:
            s = self.scenario
            keys = ("object_set", "image_width", "image_height", "fov_deg", "radius", "fixed_elevation_deg",
                    "elevation_min_deg", "elevation_max_deg", "seed")
            return json.dumps([{k: getattr(s, k) for k in keys}, background, float(object_shift_px)])

        def renderer(self, background: str = "uniform", object_shift_px: float = 0.0) -> Any:
            key = self._render_key(background, object_shift_px)
            pool = self._pool["renderer"]
            if key not in pool:
                pool[key] = super().renderer(background, object_shift_px)
            return pool[key]

        def model(self) -> Any:
            key = json.dumps(self.model_settings(), sort_keys=True, default=str)
            pool = self._pool["model"]
            if key not in pool:
                pool[key] = super().model()
            self._model = pool[key]
            return pool[key]

        def observation_model(self) -> Any:
            s = self.scenario
            key = json.dumps([self.model_settings(), s.likelihood, s.gibbs_mu], sort_keys=True, default=str)
            pool = self._pool["obs"]
            if key not in pool:
                pool[key] = super().observation_model()
            self._obs = pool[key]
            return pool[key]

    return SharedPipeline


def _SharedPipeline(scenario: Any, pool: dict[str, dict[Any, Any]], **kwargs: Any) -> Any:  # noqa: N802
    return _shared_pipeline_class()(scenario, pool, **kwargs)


# ------------------------------------------------------------------------------------------------
# CLI
# ------------------------------------------------------------------------------------------------
def _floats_arg(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from exc


def _ints_arg(text: str) -> list[int]:
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from exc


def _names_arg(allowed: Sequence[str]) -> Callable[[str], list[str]]:
    def parse(text: str) -> list[str]:
        names = [x.strip() for x in text.split(",") if x.strip()]
        bad = [n for n in names if n not in allowed]
        if bad or not names:
            raise argparse.ArgumentTypeError(f"expected comma-separated names among {', '.join(allowed)}, got {text!r}")
        return names
    return parse


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="experiment",
        description="Reproduce the paper's tables and figures (planned rl beside random and info_gain); writes "
                    "summary.json, tables.md and PNG plots into --out.")
    p.add_argument("--scenario", choices=SCENARIOS, default="cups", help="scenario (avr_nodes/config/<name>.yaml)")
    p.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    p.add_argument("--episodes-per-class", type=int, default=None,
                   help=f"evaluation episodes per class and setting (paper: {PAPER_EPISODES_PER_CLASS}; "
                        "default: the scenario's quick budget, see docs/results/README.md)")
    p.add_argument("--out", type=Path, required=True, help="output directory (created)")
    p.add_argument("--policies", type=_names_arg(POLICIES), default=None,
                   help="comma-separated among rl,random,info_gain (default all; clutter: rl,random)")
    p.add_argument("--gammas", type=_floats_arg, default=None, help="rl: gamma grid, e.g. 0,0.5,1")
    p.add_argument("--kernel-widths", type=_floats_arg, default=None, help="rl: kernel width D grid, e.g. 2,5,10")
    p.add_argument("--n-train", type=_ints_arg, default=None,
                   help="rl: N_R grid (training episodes per class); cups: gives Fig. 5")
    p.add_argument("--n-components", type=_ints_arg, default=None, help="figures: N_c grid, e.g. 5,20")
    p.add_argument("--backgrounds", type=_names_arg(BACKGROUNDS), default=None,
                   help="clutter: backgrounds among uniform,mild,heavy (default all)")
    p.add_argument("--full", action="store_true", help="the paper's full grid for the scenario")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                   help="worker processes (default min(2, cores)); results do not depend on it "
                        "(0: run in this process, for debugging)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario parameter (repeatable), e.g. --set n_particles=720")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--from-summary", type=Path, default=None, metavar="SUMMARY_JSON",
                   help="run nothing: rewrite tables.md and the plots of an existing summary.json into --out")
    p.add_argument("--source", default="avr_nodes.experiment:PipelineEpisodeSource", help=argparse.SUPPRESS)
    p.add_argument("-v", "--verbose", action="store_true")
    return p


#: Default evaluation episodes per class and setting: what the scenario's default run (the scenario's rl
#: setting and the baselines) finishes in well under 30 minutes on this 2-core machine (docs/results/).
DEFAULT_EPISODES_PER_CLASS = {"cups": 100, "figures": 10, "clutter": 5}
#: Default policies per scenario. Clutter: the information-gain look-ahead evaluates the wavelet likelihood
#: (25-shift search over 16800 model views) ~600 times per decision, minutes per step; ask for it explicitly.
DEFAULT_POLICIES = {"cups": POLICIES, "figures": POLICIES, "clutter": ("rl", "random")}


def _parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    import yaml

    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"experiment: --set expects KEY=VALUE, got {item!r}")
        out[key.strip()] = yaml.safe_load(value)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    if args.from_summary is not None:
        try:
            summary = json.loads(Path(args.from_summary).read_text())
        except (OSError, ValueError) as exc:
            raise SystemExit(f"experiment: cannot read --from-summary {args.from_summary}: {exc}") from exc
        if summary.get("format_version") != FORMAT_VERSION or "policies" not in summary:
            raise SystemExit(f"experiment: {args.from_summary} is not a summary.json of format_version "
                             f"{FORMAT_VERSION}")
        paths = write_outputs(summary, args.out, plots=not args.no_plots)
        print("wrote " + ", ".join(str(p) for p in paths))
        return 0
    if args.workers < 0:
        raise SystemExit(f"experiment: --workers must be >= 0, got {args.workers}")
    epc = args.episodes_per_class if args.episodes_per_class is not None else DEFAULT_EPISODES_PER_CLASS[args.scenario]
    if epc < 1:
        raise SystemExit(f"experiment: --episodes-per-class must be >= 1, got {epc}")
    try:
        policies = args.policies if args.policies is not None else list(DEFAULT_POLICIES[args.scenario])
        settings = default_settings(args.scenario, full=args.full, policies=policies, gammas=args.gammas,
                                    kernel_widths=args.kernel_widths, n_train=args.n_train,
                                    n_components=args.n_components, backgrounds=args.backgrounds)
    except ValueError as exc:
        raise SystemExit(f"experiment: {exc}") from exc
    kwargs: dict[str, Any] = {"scenario": args.scenario}
    overrides = _parse_overrides(args.set)
    if overrides:
        kwargs["overrides"] = overrides
    spec = SourceSpec(args.source, kwargs)
    command = "experiment " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    summary = run_experiment(spec, settings, epc, args.seed, workers=args.workers, progress=not args.no_progress,
                             scenario=args.scenario, command=command)
    paths = write_outputs(summary, args.out, plots=not args.no_plots)
    print(markdown_tables(summary))
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
