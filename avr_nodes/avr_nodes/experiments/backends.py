"""Where the experiment's episodes run: the ``EpisodeBackend`` Protocol and the local backends (this process, or a
pool of spawned worker processes with one BLAS thread each). ``ray_backend.RayBackend`` runs them on a Ray cluster.

A backend gets every task at once and yields ``(task index, outcome)`` as episodes finish, in any order: an
episode's randomness comes from its (seed, class, episode) alone (:func:`episode_seed`), so where and when a task
runs changes no record. The same holds for training episodes (``work="train"``: experience collection, paper 5.1;
``core.training.training_seed``), whose outcome is a ``core.training.TrainingEpisode`` (:func:`run_task`).

Ctrl-C reaches the pool's workers too (they share the terminal's process group): they ignore SIGINT, so only this
process sees the KeyboardInterrupt and stops the pool (no tracebacks of workers); the caller keeps what finished.
"""
from __future__ import annotations

import contextlib
import importlib
import logging
import multiprocessing as mp
import os
import signal
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np

from avr_nodes.core.training import TrainingEpisode, training_seed

from .records import EpisodeRecord, EpisodeSource
from .settings import Setting

__all__ = ["BLOCK", "WORK", "EpisodeBackend", "InProcessBackend", "Outcome", "PoolBackend", "SourceSpec", "Task",
           "TrainingSource", "Work", "episode_seed", "limit_threads", "local_backend", "run_task", "run_timed"]

log = logging.getLogger("avr.experiment")

#: One task: (index, setting, class, episode, master seed).
Task = tuple[int, Setting, int, int, int]
#: What a task does: run an evaluation episode (an ``EpisodeRecord``) or a training episode (a ``TrainingEpisode``)
Work = Literal["evaluate", "train"]
WORK: tuple[Work, ...] = ("evaluate", "train")
Outcome = EpisodeRecord | TrainingEpisode

BLOCK = 8  # episodes per setting run back to back (the task order of run_episodes; a worker's chunk)
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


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


def run_timed(source: EpisodeSource, task: Task) -> EpisodeRecord:
    """One task's episode on ``source``, its wall time in ``seconds``."""
    _, setting, class_index, episode, seed = task
    t0 = time.perf_counter()
    rec = source.run(setting, class_index, episode, episode_seed(seed, class_index, episode))
    rec.seconds = time.perf_counter() - t0
    return rec


@runtime_checkable
class TrainingSource(Protocol):
    """A source whose rl settings' training episodes can run as tasks (``PipelineEpisodeSource``)."""

    def train_episode(self, setting: Setting, class_index: int, episode: int,
                      seed: np.random.SeedSequence) -> TrainingEpisode: ...


def run_task(source: EpisodeSource, task: Task, work: Work = "evaluate") -> Outcome:
    """One task on ``source``: its evaluation episode (:func:`run_timed`) or, ``work="train"``, its training
    episode (``source.train_episode`` with ``training_seed(seed, class, episode)``)."""
    if work == "evaluate":
        return run_timed(source, task)
    if work != "train":
        raise ValueError(f"unknown work {work!r}; known: {', '.join(WORK)}")
    if not isinstance(source, TrainingSource):
        raise TypeError(f"{type(source).__name__} cannot run training episodes (it has no train_episode)")
    _, setting, class_index, episode, seed = task
    return source.train_episode(setting, class_index, episode, training_seed(seed, class_index, episode))


def limit_threads() -> None:
    """One BLAS thread in this process: one worker per core, and BLAS reductions over more threads round
    differently (a different last bit can flip a near-tie decision)."""
    with contextlib.suppress(Exception):
        from threadpoolctl import threadpool_limits  # type: ignore[import-not-found]

        threadpool_limits(1)


def single_thread_env() -> dict[str, str]:
    """The BLAS thread variables a worker needs set before it imports numpy."""
    return {v: "1" for v in _THREAD_VARS}


class EpisodeBackend(Protocol):
    """Runs tasks and yields ``(task index, outcome)`` as they finish (any order); ``work``: :func:`run_task`."""

    @property
    def workers(self) -> int: ...  # what the summary reports as its worker count

    def run(self, spec: SourceSpec, source: EpisodeSource, tasks: Sequence[Task],
            work: Work = "evaluate") -> Iterator[tuple[int, Outcome]]:
        ...


class InProcessBackend:
    """Every task in this process on the caller's ``source`` (``--workers 0``: debugging; its BLAS thread count is
    this process's, so its results may differ in the last bits)."""

    workers = 0

    def run(self, spec: SourceSpec, source: EpisodeSource, tasks: Sequence[Task],
            work: Work = "evaluate") -> Iterator[tuple[int, Outcome]]:
        for task in tasks:
            yield task[0], run_task(source, task, work)


_WORKER: dict[str, EpisodeSource] = {}


def _worker_init(spec: SourceSpec, log_level: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and terminates the pool
    logging.basicConfig(level=log_level, format="%(levelname)s %(name)s: %(message)s")
    limit_threads()
    _WORKER["source"] = spec.build()


def _worker_run(work: Work, task: Task) -> tuple[int, Outcome]:
    return task[0], run_task(_WORKER["source"], task, work)


@contextlib.contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Spawned workers read the BLAS thread variables when they import numpy: set them for the spawn. SIGINT is
    ignored while they start (an ignored signal stays ignored in a spawned child, so a Ctrl-C while they import
    prints no traceback of theirs); ``_worker_init`` ignores it again for workers the pool starts later."""
    saved = {v: os.environ.get(v) for v in _THREAD_VARS}
    os.environ.update(single_thread_env())
    main = threading.current_thread() is threading.main_thread()
    handler = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        yield
    finally:
        if handler is not None:
            signal.signal(signal.SIGINT, handler)
        for v, old in saved.items():
            if old is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = old


@dataclass(frozen=True)
class PoolBackend:
    """A pool of ``workers`` processes (``start_method`` 'spawn' or 'forkserver'), each building its own source from
    the spec and running with one BLAS thread, so 1 and 2 workers compute bit-identically."""

    workers: int = 2
    start_method: str = "spawn"

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise ValueError(f"a worker pool needs >= 1 workers, got {self.workers}")
        if self.start_method not in ("spawn", "forkserver"):
            raise ValueError(f"start_method must be 'spawn' or 'forkserver', got {self.start_method!r}")

    def run(self, spec: SourceSpec, source: EpisodeSource, tasks: Sequence[Task],
            work: Work = "evaluate") -> Iterator[tuple[int, Outcome]]:
        ctx = mp.get_context(self.start_method)
        # Chunks keep the scheduling overhead small; interleaving settings balances the load.
        chunk = max(1, min(BLOCK, len(tasks) // (self.workers * 16)))
        with _single_threaded_children():
            pool = ctx.Pool(self.workers, initializer=_worker_init, initargs=(spec, log.getEffectiveLevel()))
        with pool:
            yield from pool.imap_unordered(partial(_worker_run, work), tasks, chunksize=chunk)


def local_backend(workers: int, start_method: str = "spawn") -> EpisodeBackend:
    """``workers`` >= 1: a process pool of that many; 0: this process."""
    if workers <= 0:
        return InProcessBackend()
    return PoolBackend(workers, start_method)
