"""What the statistics need from one evaluation episode (``EpisodeRecord``) and where episodes come from
(``EpisodeSource``)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from .settings import Setting

__all__ = ["FORMAT_VERSION", "VOLATILE_FIELDS", "EpisodeRecord", "EpisodeSource", "without_volatile"]

#: The version of the ``summary.json`` schema (docs/results/README.md).
FORMAT_VERSION = 1
#: The fields of a summary that a re-run changes by itself: run times (of the run, of preparing and evaluating a
#: setting, of an episode), the date, the machine, the worker count, the command line and the provenance (commit,
#: dirty flag, package versions).
VOLATILE_FIELDS = frozenset({"run_time_seconds", "date_utc", "machine", "workers", "command", "prepare_seconds",
                             "evaluate_cpu_seconds", "episode_seconds_mean", "provenance"})


def without_volatile(summary: object) -> object:
    """A summary (or any part of one) without ``VOLATILE_FIELDS`` at any depth: what must be the same for the
    same seed, whatever the machine, the load and the number of workers."""
    if isinstance(summary, dict):
        return {k: without_volatile(v) for k, v in summary.items() if k not in VOLATILE_FIELDS}
    if isinstance(summary, list):
        return [without_volatile(v) for v in summary]
    return summary


@dataclass
class EpisodeRecord:
    """What the statistics need from one evaluation episode.

    ``probs[t-1]`` are the class probabilities (Eq. 16) after t fused views, shape (T, K); an
    episode always has T = T_max rows. ``pose_error[t-1]`` is the absolute error (degrees, per axis;
    azimuth wrapped to [0, 180]) of the pose estimate of the true class after t views, or None.
    ``travel_rad[t-2]`` / ``duration_s[t-2]``: the joint travel (rad) and duration (s) of the move before view t
    (shape (T-1,)), when the environment reports travel (a scenario with an ``arm``, ``core.travel``), else None.
    ``train_seed``: the training seed of the experience base the episode's policy used (rl), None
    without one.
    """

    class_index: int
    episode: int
    probs: np.ndarray
    pose_error: np.ndarray | None = None
    seconds: float = 0.0
    moves: np.ndarray | None = None
    pose_error_true_class: np.ndarray | None = None
    travel_rad: np.ndarray | None = None
    duration_s: np.ndarray | None = None
    train_seed: int | None = None

    def __post_init__(self) -> None:
        self.probs = np.asarray(self.probs, dtype=np.float64)
        if self.probs.ndim != 2:
            raise ValueError(f"EpisodeRecord.probs must have shape (T, K), got {self.probs.shape}")
        t = self.probs.shape[0]
        if self.pose_error is not None:
            self.pose_error = np.asarray(self.pose_error, dtype=np.float64).reshape(t, -1)
        if self.pose_error_true_class is not None:
            self.pose_error_true_class = np.asarray(self.pose_error_true_class, dtype=np.float64).reshape(t, -1)
        for name in ("travel_rad", "duration_s"):
            v = getattr(self, name)
            if v is not None:
                setattr(self, name, np.asarray(v, dtype=np.float64).reshape(t - 1))


class EpisodeSource(Protocol):
    """Where episodes come from. Built once per worker process from a picklable spec.

    A source may also offer ``canonical(setting)``: a key under which settings that are the same run
    (e.g. N_R given explicitly at the scenario's value) are run once and reported under every name, and
    ``setting_config(setting)``: what the setting's run resolved beyond its parameters (e.g. a calibrated Gibbs mu),
    stored in its summary entry as ``resolved``.
    """

    class_names: tuple[str, ...]
    t_max: int
    threshold: float
    pose_dims: int

    def config(self) -> dict[str, Any]: ...

    def prepare(self, setting: Setting) -> None: ...

    def run(self, setting: Setting, class_index: int, episode: int, seed: np.random.SeedSequence) -> EpisodeRecord: ...
