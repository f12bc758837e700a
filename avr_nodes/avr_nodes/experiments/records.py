"""What the statistics need from one evaluation episode (``EpisodeRecord``) and where episodes come from
(``EpisodeSource``)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from .settings import Setting

__all__ = ["FORMAT_VERSION", "EpisodeRecord", "EpisodeSource"]

#: The version of the ``summary.json`` schema (docs/results/README.md).
FORMAT_VERSION = 1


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
    """Where episodes come from. Built once per worker process from a picklable spec.

    A source may also offer ``canonical(setting)``: a key under which settings that are the same run
    (e.g. N_R given explicitly at the scenario's value) are run once and reported under every name.
    """

    class_names: tuple[str, ...]
    t_max: int
    threshold: float
    pose_dims: int

    def config(self) -> dict[str, Any]: ...

    def prepare(self, setting: Setting) -> None: ...

    def run(self, setting: Setting, class_index: int, episode: int, seed: np.random.SeedSequence) -> EpisodeRecord: ...
