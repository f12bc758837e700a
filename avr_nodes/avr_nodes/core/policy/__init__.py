"""Viewpoint selection policies (paper 5.2, Eq. 21-23, 31) and two baselines, one interface (``Policy``).

- ``rl``: :class:`~.kernel_q.KernelQPolicy` (Eq. 22-23), settings in :class:`~.kernel_q.KernelQConfig`.
- ``random``: :class:`~.random.RandomPolicy`, a uniform move within the bounds.
- ``info_gain``: :class:`~.info_gain.InformationGainPolicy`: one-step look-ahead; the move minimising the
  expected entropy of the next class distribution (or of the whole particle distribution,
  ``target="belief"``), predicting the next observation from the observation model's expected features at
  hypotheses drawn from the current belief.

Moves, bounds and tie rules: :mod:`.base`. Nothing here imports rclpy.
"""
from __future__ import annotations

from typing import Any

from ..experience import ExperienceBase
from ..protocols import PredictiveObservationModel
from .base import Policy, action_bounds, best_indices, first_best, pick_best, uniform_moves, wrap_move
from .info_gain import InformationGainPolicy
from .kernel_q import REFINE_METHODS, SEARCH_METHODS, KernelQConfig, KernelQPolicy, QDiagnostics
from .random import RandomPolicy

__all__ = ["POLICY_NAMES", "REFINE_METHODS", "SEARCH_METHODS", "InformationGainPolicy", "KernelQConfig",
           "KernelQPolicy", "Policy", "QDiagnostics", "RandomPolicy", "action_bounds", "best_indices", "first_best",
           "make_policy", "pick_best", "uniform_moves", "wrap_move"]

POLICY_NAMES = ("rl", "random", "info_gain")


def make_policy(name: str, experience: ExperienceBase | None = None,
                observation_model: PredictiveObservationModel | None = None, **knobs: Any) -> Policy:
    """A policy by name: ``rl`` (needs ``experience``; ``knobs``: the fields of ``KernelQConfig``), ``random``,
    ``info_gain`` (needs ``observation_model``; ``knobs``: ``InformationGainPolicy``'s keywords)."""
    if name == "random":
        return RandomPolicy()
    if name == "rl":
        if experience is None:
            raise ValueError("policy 'rl' needs an experience base (train one first)")
        return KernelQPolicy(experience, KernelQConfig.from_knobs(**knobs))
    if name == "info_gain":
        if observation_model is None:
            raise ValueError("policy 'info_gain' needs an observation model")
        return InformationGainPolicy(observation_model, **knobs)
    raise ValueError(f"unknown policy {name!r}; known: {', '.join(POLICY_NAMES)}")
