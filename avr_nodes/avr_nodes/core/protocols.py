"""The interfaces the episode loop (paper 2.1, Fig. 1) and the look-ahead are written against.

- :class:`Environment`: reset to a class and a start pose, execute moves, return images (docs/architecture.md).
- :class:`ObservationModel`: image -> features -> per-particle log likelihood (``likelihood.GibbsLikelihood``,
  ``likelihood.GaussianLikelihood``); :class:`PredictiveObservationModel` also predicts the features at a
  (class, pose) (Eq. 7), for the information-gain look-ahead; :class:`BatchedLikelihood` evaluates many
  observations at once.
- :class:`BeliefFilter`: the Condensation filter's episode interface (``fusion.ParticleFilter``).
- :class:`TerminationRule`: stop or go on (``termination.Termination``).
- :class:`RewardFunction`: ``(belief, terminal, action) -> float`` (``rewards.Reward``).

The viewpoint policy's interface is ``policy.Policy``. Nothing here imports rclpy.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from .termination import TerminationDecision
from .types import Belief, PoseSpace

__all__ = ["BatchedLikelihood", "BeliefFilter", "Environment", "LogLikelihoodFn", "ObservationModel", "PredictiveObservationModel",
           "RewardFunction", "Seeded", "SeededEnvironment", "SeededFilter", "TerminationRule"]

#: ``(classes (M,), poses (M, D)) -> log likelihood (M,)`` of one observation
LogLikelihoodFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


@runtime_checkable
class Environment(Protocol):
    space: PoseSpace
    class_names: tuple[str, ...]

    def reset(self, class_index: int, start_pose: np.ndarray) -> np.ndarray: ...

    def move(self, action: np.ndarray) -> np.ndarray: ...

    @property
    def true_pose(self) -> np.ndarray: ...


class Seeded(Protocol):
    """An object that draws its randomness from its ``rng`` attribute (reseeded per episode)."""

    rng: np.random.Generator


class SeededEnvironment(Environment, Protocol):
    """An environment whose motion and image noise come from its ``rng`` (``core.episode.RenderEnvironment``)."""

    rng: np.random.Generator


@runtime_checkable
class ObservationModel(Protocol):
    def observe(self, image: np.ndarray) -> np.ndarray: ...

    def log_likelihood(self, features: np.ndarray, classes: np.ndarray, poses: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class PredictiveObservationModel(Protocol):
    """What the information-gain look-ahead needs (``log_likelihood_many`` is used when present)."""

    def log_likelihood(self, features: np.ndarray, classes: np.ndarray, poses: np.ndarray) -> np.ndarray: ...

    def expected_features(self, classes: np.ndarray, poses: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class BatchedLikelihood(Protocol):
    """``log_likelihood`` for S observations at the same M particles at once: (S, M)."""

    def log_likelihood_many(self, features: np.ndarray, classes: np.ndarray, poses: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class BeliefFilter(Protocol):
    def reset(self) -> Belief: ...

    def step(self, action: np.ndarray | None, loglik_fn: LogLikelihoodFn) -> bool: ...

    @property
    def belief(self) -> Belief: ...


class SeededFilter(BeliefFilter, Protocol):
    """A belief filter whose noise comes from its ``rng`` (``core.fusion.ParticleFilter``)."""

    rng: np.random.Generator


@runtime_checkable
class TerminationRule(Protocol):
    t_max: int

    def check(self, belief: Belief, t: int) -> TerminationDecision: ...


@runtime_checkable
class RewardFunction(Protocol):
    def __call__(self, belief: Belief, terminal: bool, action: np.ndarray) -> float: ...
