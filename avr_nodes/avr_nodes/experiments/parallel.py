"""Running the experiment: every (setting, class, episode) on a backend (``backends``: this process or a pool of
worker processes with one BLAS thread each; ``ray_backend``: a Ray cluster), the randomness of an episode from its
(seed, class, episode) alone, and the summary of all settings. The training episodes of the rl settings whose
experience base is not cached yet run on the same backend first (:func:`train_settings`).

Ctrl-C (or SIGTERM, which the command line turns into one) during a run raises :class:`RunInterrupted`, which
carries the records of the episodes that finished and a partial summary of them (``"interrupted": true``); a run
given those records back (``done``) runs only the missing episodes and gives the records of one uninterrupted run."""
from __future__ import annotations

import dataclasses
import logging
import os
import platform
import time
from collections.abc import Hashable, Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

from avr_nodes.core.policy import needs_experience
from avr_nodes.core.progress import bar as progress_bar
from avr_nodes.core.training import TrainingEpisode

from .backends import BLOCK, EpisodeBackend, SourceSpec, Task, episode_seed, local_backend
from .bases import base_groups, pooled_base_entries, stamp_train_seeds
from .intervals import calibration, comparisons, record_intervals
from .records import FORMAT_VERSION, EpisodeRecord, EpisodeSource
from .settings import CUPS_THEORETICAL_MIN_VIEWS, PAPER_EPISODES_PER_CLASS, Setting, dedupe_settings
from .statistics import summarize

__all__ = ["Done", "RunInterrupted", "SourceSpec", "TrainableSource", "episode_seed", "run_episodes", "run_experiment",
           "train_settings"]


@runtime_checkable
class TrainableSource(Protocol):
    """A source that says which settings still need their experience base and stores one built elsewhere
    (``sources.PipelineEpisodeSource``); ``train_episode`` runs in the workers (``backends.TrainingSource``)."""

    def prepare_model(self, setting: Setting) -> None: ...  # what the workers load (the model), built or loaded

    # (episodes per class (0: none needed), training seed, the base's identity: settings of one base train once)
    def training_needed(self, setting: Setting) -> tuple[int, int, str]: ...

    def store_training(self, setting: Setting, episodes: Sequence[TrainingEpisode]) -> None: ...

log = logging.getLogger("avr.experiment")

#: Finished episode records of an earlier run: setting name -> its records (``provenance.read_episodes``).
Done = Mapping[str, Sequence[EpisodeRecord]]


class RunInterrupted(KeyboardInterrupt):
    """A run stopped by Ctrl-C or SIGTERM: ``records`` the finished episodes' records per setting (``run_episodes``:
    by Setting; ``run_experiment``: by setting name, in task order), ``finished`` of ``planned`` episodes, and
    (``run_experiment``) the partial ``summary`` of the finished ones."""

    def __init__(self, records: Mapping[Any, list[EpisodeRecord]], finished: int, planned: int,
                 summary: dict[str, Any] | None = None) -> None:
        super().__init__(f"interrupted after {finished} of {planned} episodes")
        self.records = dict(records)
        self.finished = finished
        self.planned = planned
        self.summary = summary


def run_episodes(spec: SourceSpec, source: EpisodeSource, settings: Sequence[Setting], episodes_per_class: int,
                 seed: int, workers: int, progress: bool = True, start_method: str = "spawn",
                 backend: EpisodeBackend | None = None, done: Done | None = None) -> dict[Setting, list[EpisodeRecord]]:
    """Run every (setting, class, episode) and return the records per setting, in a fixed order.

    ``done``: records of an earlier run (setting name -> records) taken as they are; only the other tasks run.
    Ctrl-C raises :class:`RunInterrupted` with the records finished so far (``done``'s among them).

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
    known = {(name, r.class_index, r.episode): r for name, recs in (done or {}).items() for r in recs}
    results: list[EpisodeRecord | None] = [known.get((s.name, c, e)) for _, s, c, e, _ in tasks]
    todo = [t for t, r in zip(tasks, results) if r is None]
    bar = progress_bar(total=len(todo), enabled=progress, desc="episodes", unit="ep", smoothing=0.05)
    try:
        if todo:
            for i, rec in backend.run(spec, source, todo):
                assert isinstance(rec, EpisodeRecord)
                results[i] = rec
                bar.update(1)
    except KeyboardInterrupt:
        raise RunInterrupted(_per_setting(settings, tasks, results), sum(r is not None for r in results),
                             len(tasks)) from None
    finally:
        bar.close()
    missing = [t for t, r in zip(tasks, results) if r is None]
    if missing:
        raise RuntimeError(f"the backend returned no record for {len(missing)} of {len(tasks)} episodes (first: "
                           f"setting {missing[0][1].name}, class {missing[0][2]}, episode {missing[0][3]})")
    return _per_setting(settings, tasks, results)


def _per_setting(settings: Sequence[Setting], tasks: Sequence[Task],
                 results: Sequence[EpisodeRecord | None]) -> dict[Setting, list[EpisodeRecord]]:
    """The records (those not None) per setting, in task order."""
    out: dict[Setting, list[EpisodeRecord]] = {s: [] for s in settings}
    for (_, s, _, _, _), maybe in zip(tasks, results):
        if maybe is not None:
            out[s].append(maybe)
    return out


def train_settings(spec: SourceSpec, source: EpisodeSource, settings: Sequence[Setting],
                   backend: EpisodeBackend, progress: bool = True) -> dict[str, float]:
    """Run the training episodes of every rl setting whose base the source still needs on ``backend`` (all
    settings' episodes in one run, so the workers stay busy), then store each setting's base. Returns the wall
    time per trained setting (the run's time shared by their episode counts). A source that cannot take bases
    built elsewhere trains in ``prepare``. The training seed is the setting's (its scenario's ``seed``), not the
    experiment's: a base is the same for every experiment seed, as the cache key says."""
    if not isinstance(source, TrainableSource):
        return {}
    k = len(source.class_names)
    plans: dict[str, tuple[Setting, int, int]] = {}
    for s in settings:
        if needs_experience(s.policy):
            n, seed, key = source.training_needed(s)
            if n > 0 and key not in plans:
                plans[key] = (s, int(n), int(seed))
    todo = [(s, n) for s, n, _ in plans.values()]
    seeds = {s: seed for s, _, seed in plans.values()}
    if not todo:
        return {}
    t0 = time.perf_counter()
    tasks: list[Task] = [(i, s, c, e, seeds[s]) for i, (s, c, e) in
                         enumerate((s, c, e) for s, n in todo for c in range(k) for e in range(n))]
    done: list[TrainingEpisode | None] = [None] * len(tasks)
    bar = progress_bar(total=len(tasks), enabled=progress, desc="training episodes", unit="ep", smoothing=0.05)
    try:
        for i, ep in backend.run(spec, source, tasks, work="train"):
            assert isinstance(ep, TrainingEpisode)
            done[i] = ep
            bar.update(1)
    finally:
        bar.close()
    if any(d is None for d in done):
        raise RuntimeError(f"the backend returned {sum(d is None for d in done)} of {len(tasks)} training episodes "
                           "without a result")
    start = 0
    for s, n in todo:
        source.store_training(s, [d for d in done[start:start + n * k] if d is not None])
        start += n * k
    wall = time.perf_counter() - t0
    return {s.name: wall * n * k / len(tasks) for s, n in todo}


def run_experiment(spec: SourceSpec, settings: Sequence[Setting], episodes_per_class: int, seed: int,
                   workers: int = 2, progress: bool = True, scenario: str = "",
                   command: str | None = None, backend: EpisodeBackend | None = None,
                   records_out: dict[str, list[EpisodeRecord]] | None = None,
                   done: Done | None = None) -> dict[str, Any]:
    """Prepare (model, training) every setting, run the evaluation episodes on ``backend`` (default: the local one
    of ``workers``), return the summary dict. ``records_out`` (optional) receives every setting's episode records
    by setting name (``provenance.write_episodes`` stores them beside the summary). ``done``: the records of an
    interrupted run of the same settings and seed (setting name -> records); only the missing episodes run.

    Ctrl-C (KeyboardInterrupt) while preparing or evaluating raises :class:`RunInterrupted` with the finished
    records by setting name (also put into ``records_out``) and the summary of them, marked ``"interrupted": true``
    with ``episodes_finished`` and ``episodes_planned``."""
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
    try:
        return _prepare_and_run(spec, source, settings, unique, same_as, prepare_times, backend, episodes_per_class,
                                seed, workers, progress, scenario, command, t_start, records_out, done)
    except KeyboardInterrupt as exc:
        if isinstance(exc, RunInterrupted):
            ran, finished, planned = exc.records, exc.finished, exc.planned
        else:  # while preparing: only the given records
            ran = {s: list((done or {}).get(s.name, ())) for s in unique}
            finished = sum(len(v) for v in ran.values())
            planned = len(unique) * len(source.class_names) * episodes_per_class
        t_done = time.perf_counter()
        by_name: dict[str, list[EpisodeRecord]] = {}
        summary = _summary(source, settings, same_as, ran, prepare_times, backend, seed, episodes_per_class, scenario,
                           command, (t_start, min(t_done, t_start + sum(prepare_times.values())), t_done), by_name)
        summary.update(interrupted=True, episodes_finished=finished, episodes_planned=planned)
        if records_out is not None:
            records_out.update(by_name)
        raise RunInterrupted(by_name, finished, planned, summary) from None


def _prepare_and_run(spec: SourceSpec, source: EpisodeSource, settings: Sequence[Setting], unique: list[Setting],
                     same_as: Mapping[Setting, Setting], prepare_times: dict[str, float], backend: EpisodeBackend,
                     episodes_per_class: int, seed: int, workers: int, progress: bool, scenario: str,
                     command: str | None, t_start: float, records_out: dict[str, list[EpisodeRecord]] | None,
                     done: Done | None) -> dict[str, Any]:
    """The preparation of the ``unique`` settings, their episodes and the summary of every setting."""
    if isinstance(source, TrainableSource):  # the models first, then every missing base's training on the backend
        for s in unique:
            t0 = time.perf_counter()
            source.prepare_model(s)
            prepare_times[s.name] = time.perf_counter() - t0
        for name, wall in train_settings(spec, source, unique, backend, progress).items():
            prepare_times[name] += wall
    for s in progress_bar(unique, enabled=progress, desc="prepare (model, training)", unit="setting"):
        t0 = time.perf_counter()
        source.prepare(s)
        prepare_times[s.name] = prepare_times.get(s.name, 0.0) + time.perf_counter() - t0
    t_prepared = time.perf_counter()
    ran = run_episodes(spec, source, unique, episodes_per_class, seed, workers, progress, backend=backend,
                       done=done)
    t_done = time.perf_counter()
    return _summary(source, settings, same_as, ran, prepare_times, backend, seed, episodes_per_class, scenario,
                    command, (t_start, t_prepared, t_done), records_out)


def _summary(source: EpisodeSource, settings: Sequence[Setting], same_as: Mapping[Setting, Setting],
             ran: Mapping[Setting, list[EpisodeRecord]], prepare_times: dict[str, float], backend: EpisodeBackend,
             seed: int, episodes_per_class: int, scenario: str, command: str | None,
             times: tuple[float, float, float], records_out: dict[str, list[EpisodeRecord]] | None) -> dict[str, Any]:
    """The summary of the records ``ran`` (per unique setting; ``same_as``: every setting's unique one)."""
    t_start, t_prepared, t_done = times
    records = {s: ran[same_as[s]] for s in settings}
    if records_out is not None:
        records_out.update({s.name: records[s] for s in settings})
    prepare_times.update({s.name: prepare_times.get(same_as[s].name, 0.0) for s in settings})
    train_seeds = stamp_train_seeds(source, records)  # every record names its experience base (rl)
    policies = _policy_entries(source, settings, records, prepare_times)
    for name, base_seed in train_seeds.items():
        if base_seed is not None and name in policies:
            policies[name]["train_seed"] = base_seed
    groups = base_groups(settings)  # several bases of one row (--train-seeds): pooled by the row
    policies.update(pooled_base_entries(groups, records, policies, float(source.threshold),
                                        len(source.class_names)))
    compared = {s.name: records[s] for s in settings if records[s]}
    compared.update({n: [r for s in g for r in records[s]] for n, g in groups.items()
                     if n in policies})
    compared_policies = {**{s.name: s.policy for s in settings}, **{n: "rl" for n in groups}}
    config = source.config()
    summary: dict[str, Any] = {
        "format_version": FORMAT_VERSION,
        "scenario": scenario,
        # the object set the episodes showed (a set of one's own on the cups scenario is not cups)
        "object_set": str((config.get("parameters") or {}).get("object_set") or ""),
        "seed": int(seed),
        "episodes_per_class": int(episodes_per_class),
        "paper_episodes_per_class": PAPER_EPISODES_PER_CLASS,
        "class_names": list(source.class_names),
        "t_max": int(source.t_max),
        "certainty_threshold": float(source.threshold),
        "config": config,
        "settings": [{"name": s.name, "policy": s.policy, **s.params(), "groups": list(s.groups)} for s in settings],
        "train_seeds": sorted({t for t in train_seeds.values() if t is not None}),
        "policies": policies,
        "comparisons": comparisons(compared, compared_policies, float(source.threshold)),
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
    if (scenario == "cups" and tuple(source.class_names) == ("A1", "A2", "B1", "B2")  # the paper's cups only, not
            and summary["object_set"] in ("", "cups")):  # another object set run on the cups scenario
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
        if not records[s]:  # an interrupted run's setting that finished no episode
            continue
        entry = summarize(records[s], source.threshold, len(source.class_names))
        entry["rate_at_t_ci95"] = record_intervals(records[s])
        entry["calibration"] = calibration(records[s], float(source.threshold))
        entry["policy"] = s.policy
        entry["setting"] = s.params()
        entry["groups"] = list(s.groups)
        entry["prepare_seconds"] = prepare_times[s.name]
        resolved = getattr(source, "setting_config", None)
        if resolved is not None and (extra := resolved(s)):
            entry["resolved"] = extra
        entry["evaluate_cpu_seconds"] = float(sum(r.seconds for r in records[s]))
        policies[s.name] = entry
    pooled: dict[str, list[Setting]] = {}
    for s in settings:
        if s.background is not None and records[s]:
            pooled.setdefault(dataclasses.replace(s, background=None).name, []).append(s)
    for name, group in pooled.items():
        if len(group) > 1 and name not in policies:
            entry = summarize([r for s in group for r in records[s]], source.threshold, len(source.class_names))
            params = dataclasses.replace(group[0], background=None).params()
            entry.update(policy=group[0].policy, setting={**params, "background": "pooled"}, groups=["pooled"])
            policies[name] = entry
    return policies
