"""Running the experiment: every (setting, class, episode) on a backend (``backends``: this process or a pool of
worker processes with one BLAS thread each; ``ray_backend``: a Ray cluster), the randomness of an episode from its
(seed, class, episode) alone, and the summary of all settings."""
from __future__ import annotations

import dataclasses
import logging
import os
import platform
import time
from collections.abc import Hashable, Sequence
from typing import Any

from avr_nodes.core.progress import bar as progress_bar

from .backends import BLOCK, EpisodeBackend, SourceSpec, Task, episode_seed, local_backend
from .records import FORMAT_VERSION, EpisodeRecord, EpisodeSource
from .settings import CUPS_THEORETICAL_MIN_VIEWS, PAPER_EPISODES_PER_CLASS, Setting, dedupe_settings
from .statistics import summarize

__all__ = ["SourceSpec", "episode_seed", "run_episodes", "run_experiment"]

log = logging.getLogger("avr.experiment")


def run_episodes(spec: SourceSpec, source: EpisodeSource, settings: Sequence[Setting], episodes_per_class: int,
                 seed: int, workers: int, progress: bool = True, start_method: str = "spawn",
                 backend: EpisodeBackend | None = None) -> dict[Setting, list[EpisodeRecord]]:
    """Run every (setting, class, episode) and return the records per setting, in a fixed order.

    ``backend`` None: the local one of ``workers`` (``backends.local_backend``): >= 1 a pool of that many processes
    (``start_method`` 'spawn' or 'forkserver'), each building its own source from ``spec`` and running with one
    BLAS thread, so 1 and 2 workers compute bit-identically (BLAS reductions with more threads round differently,
    and a different rounding can flip a decision); 0 runs in this process with ``source`` (debugging; its BLAS
    thread count is this process's, so its results may differ in the last bits). Any backend gives the same
    records: they are put back in task order whatever order they finish in.
    """
    if episodes_per_class < 1:
        raise ValueError(f"--episodes-per-class must be >= 1, got {episodes_per_class}")
    if backend is None:
        backend = local_backend(workers, start_method)
    k = len(source.class_names)
    # Task order (the records are put back per setting below, so it changes no result): per class, blocks of
    # ``BLOCK`` episodes, and in a block every setting runs its episodes one after the other. A chunk (one
    # setting, consecutive episodes) then keeps that setting's stored states warm in the cache, and the
    # settings of a block share their start poses and first images (common random numbers), which a
    # deterministic renderer draws once per worker (``sources.MemoRender``).
    triples = [(s, c, e) for c in range(k) for b in range(0, episodes_per_class, BLOCK) for s in settings
               for e in range(b, min(b + BLOCK, episodes_per_class))]
    tasks: list[Task] = [(i, s, c, e, int(seed)) for i, (s, c, e) in enumerate(triples)]
    results: list[EpisodeRecord | None] = [None] * len(tasks)
    bar = progress_bar(total=len(tasks), enabled=progress, desc="episodes", unit="ep", smoothing=0.05)
    try:
        for i, rec in backend.run(spec, source, tasks):
            results[i] = rec
            bar.update(1)
    finally:
        bar.close()
    missing = [t for t, r in zip(tasks, results) if r is None]
    if missing:
        raise RuntimeError(f"the backend returned no record for {len(missing)} of {len(tasks)} episodes (first: "
                           f"setting {missing[0][1].name}, class {missing[0][2]}, episode {missing[0][3]})")
    out: dict[Setting, list[EpisodeRecord]] = {s: [] for s in settings}
    for (_, s, _, _, _), maybe in zip(tasks, results):
        assert maybe is not None
        out[s].append(maybe)
    return out


def run_experiment(spec: SourceSpec, settings: Sequence[Setting], episodes_per_class: int, seed: int,
                   workers: int = 2, progress: bool = True, scenario: str = "",
                   command: str | None = None, backend: EpisodeBackend | None = None) -> dict[str, Any]:
    """Prepare (model, training) every setting, run the evaluation episodes on ``backend`` (default: the local one
    of ``workers``), return the summary dict."""
    if backend is None:
        backend = local_backend(workers)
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
    ran = run_episodes(spec, source, unique, episodes_per_class, seed, workers, progress, backend=backend)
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
        "workers": int(backend.workers),
        "machine": {"cpu_count": os.cpu_count(), "python": platform.python_version(),
                    "platform": platform.platform(), **_backend_entry(backend)},
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "command": command,
    }
    if scenario == "cups":
        summary["theoretical_min_views"] = CUPS_THEORETICAL_MIN_VIEWS
    return summary


def _backend_entry(backend: EpisodeBackend) -> dict[str, Any]:
    """What a non-local backend adds to the summary's (volatile) ``machine``: e.g. ``{"backend": {"name": "ray",
    ...}}``; nothing for the local ones, whose summaries stay as they were."""
    describe = getattr(backend, "describe", None)
    return {"backend": describe()} if describe is not None else {}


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
