"""Running the experiment: every (setting, class, episode) on a pool of worker processes with one BLAS thread
each, the randomness of an episode from its (seed, class, episode) alone, and the summary of all settings."""
from __future__ import annotations

import contextlib
import dataclasses
import importlib
import logging
import multiprocessing as mp
import os
import platform
import time
from collections.abc import Hashable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from avr_nodes.core.progress import bar as progress_bar

from .records import FORMAT_VERSION, EpisodeRecord, EpisodeSource
from .settings import CUPS_THEORETICAL_MIN_VIEWS, PAPER_EPISODES_PER_CLASS, Setting, dedupe_settings
from .statistics import summarize

__all__ = ["SourceSpec", "episode_seed", "run_episodes", "run_experiment"]

log = logging.getLogger("avr.experiment")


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
        source: EpisodeSource = fn(**self.kwargs)
        return source


def episode_seed(seed: int, class_index: int, episode: int) -> np.random.SeedSequence:
    """The randomness of one evaluation episode: independent of workers, order and setting."""
    return np.random.SeedSequence(entropy=int(seed), spawn_key=(int(class_index), int(episode)))


#: One task: (index, setting, class, episode, master seed).
Task = tuple[int, Setting, int, int, int]

_WORKER: dict[str, EpisodeSource] = {}
_BLOCK = 8  # episodes per setting run back to back (the task order of run_episodes; the worker chunk size)
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _worker_init(spec: SourceSpec, log_level: int) -> None:
    logging.basicConfig(level=log_level, format="%(levelname)s %(name)s: %(message)s")
    _limit_threads()
    _WORKER["source"] = spec.build()


def _limit_threads() -> None:
    # One process per core: BLAS threads inside each would oversubscribe the cores.
    with contextlib.suppress(Exception):
        from threadpoolctl import threadpool_limits  # type: ignore[import-not-found]

        threadpool_limits(1)


@contextlib.contextmanager
def _single_threaded_children() -> Iterator[None]:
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


def _run_timed(source: EpisodeSource, task: Task) -> EpisodeRecord:
    _, setting, class_index, episode, seed = task
    t0 = time.perf_counter()
    rec = source.run(setting, class_index, episode, episode_seed(seed, class_index, episode))
    rec.seconds = time.perf_counter() - t0
    return rec


def _worker_run(task: Task) -> tuple[int, EpisodeRecord]:
    return task[0], _run_timed(_WORKER["source"], task)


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
    if episodes_per_class < 1:
        raise ValueError(f"--episodes-per-class must be >= 1, got {episodes_per_class}")
    k = len(source.class_names)
    # Task order (the records are put back per setting below, so it changes no result): per class, blocks of
    # ``_BLOCK`` episodes, and in a block every setting runs its episodes one after the other. A chunk (one
    # setting, consecutive episodes) then keeps that setting's stored states warm in the cache, and the
    # settings of a block share their start poses and first images (common random numbers), which a
    # deterministic renderer draws once per worker (``sources.MemoRender``).
    triples = [(s, c, e) for c in range(k) for b in range(0, episodes_per_class, _BLOCK) for s in settings
               for e in range(b, min(b + _BLOCK, episodes_per_class))]
    tasks: list[Task] = [(i, s, c, e, int(seed)) for i, (s, c, e) in enumerate(triples)]
    results: list[EpisodeRecord | None] = [None] * len(tasks)
    bar = progress_bar(total=len(tasks), enabled=progress, desc="episodes", unit="ep", smoothing=0.05)
    try:
        if workers <= 0:
            for task in tasks:
                results[task[0]] = _run_timed(source, task)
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


def run_experiment(spec: SourceSpec, settings: Sequence[Setting], episodes_per_class: int, seed: int,
                   workers: int = 2, progress: bool = True, scenario: str = "",
                   command: str | None = None) -> dict[str, Any]:
    """Prepare (model, training) every setting, run the evaluation episodes, return the summary dict."""
    t_start = time.perf_counter()
    settings = dedupe_settings(settings)
    source = spec.build()
    # Settings that the source resolves to the same run (e.g. N_R given explicitly at its scenario
    # value) are run once and reported under every name.
    canonical = getattr(source, "canonical", None)
    first: dict[Hashable, Setting] = {}
    same_as: dict[Setting, Setting] = {}
    for s in settings:
        key = canonical(s) if canonical is not None else s.identity
        same_as[s] = first.setdefault(key, s)
    unique = list(first.values())
    prepare_times: dict[str, float] = {}
    for s in progress_bar(unique, enabled=progress, desc="prepare (model, training)", unit="setting"):
        t0 = time.perf_counter()
        source.prepare(s)
        prepare_times[s.name] = time.perf_counter() - t0
    t_prepared = time.perf_counter()
    ran = run_episodes(spec, source, unique, episodes_per_class, seed, workers, progress)
    t_done = time.perf_counter()
    records = {s: ran[same_as[s]] for s in settings}
    prepare_times.update({s.name: prepare_times[same_as[s].name] for s in settings})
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
        "policies": _policy_entries(source, settings, records, prepare_times),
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


def _policy_entries(source: EpisodeSource, settings: Sequence[Setting], records: dict[Setting, list[EpisodeRecord]],
                    prepare_times: dict[str, float]) -> dict[str, Any]:
    """The ``policies`` of the summary: one entry per setting, plus (clutter) the same policy setting on several
    backgrounds pooled under its name without the background (e.g. "rl", "random"), unless a setting of that
    name exists."""
    policies: dict[str, Any] = {}
    for s in settings:
        entry = summarize(records[s], source.threshold, len(source.class_names))
        entry["policy"] = s.policy
        entry["setting"] = s.params()
        entry["groups"] = list(s.groups)
        entry["prepare_seconds"] = prepare_times[s.name]
        entry["evaluate_cpu_seconds"] = float(sum(r.seconds for r in records[s]))
        policies[s.name] = entry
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
    return policies
