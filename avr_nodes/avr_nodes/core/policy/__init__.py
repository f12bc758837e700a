"""Viewpoint selection policies (paper 5.2, Eq. 21-23, 31) and two baselines, one interface (``Policy``).

- ``rl``: :class:`~.kernel_q.KernelQPolicy` (Eq. 22-23), settings in :class:`~.kernel_q.KernelQConfig`.
- ``random``: :class:`~.random.RandomPolicy`, a uniform move within the bounds.
- ``info_gain``: :class:`~.info_gain.InformationGainPolicy`: one-step look-ahead; the move minimising the
  expected entropy of the next class distribution (or of the whole particle distribution,
  ``target="belief"``), predicting the next observation from the observation model's expected features at
  hypotheses drawn from the current belief.
- ``info_gain_cost``: :class:`~.info_gain_cost.InformationGainCostPolicy`: the same look-ahead, the move
  maximising expected information gain minus lambda x expected arm travel (needs a travel estimate).
- ``lookahead``: :class:`~.lookahead.LookaheadPolicy`: a PFT-DPW tree search over the particle
  belief valuing sequences of moves (information gain minus lambda x travel), settings in
  :class:`~.lookahead.LookaheadConfig`.

Every policy by name, the built-ins' specs and the plug-ins of entry point group ``avr.policies`` (a package
of its own, docs/plugins.md): :mod:`.registry`. Moves, bounds and tie rules: :mod:`.base`. Nothing here imports
rclpy.
"""
from __future__ import annotations

from typing import Any

from ..experience import ExperienceBase
from ..protocols import PredictiveObservationModel
from .base import Policy, action_bounds, best_indices, first_best, pick_best, uniform_moves, wrap_move
from .info_gain import InformationGainPolicy
from .info_gain_cost import InformationGainCostPolicy, TravelEstimate
from .kernel_q import REFINE_METHODS, SEARCH_METHODS, KernelQConfig, KernelQPolicy, QDiagnostics
from .lookahead import LookaheadConfig, LookaheadPolicy
from .random import RandomPolicy
from .registry import (
    ENTRY_POINT_GROUP,
    POLICY_NAMES,
    PolicyParts,
    PolicyPluginError,
    PolicySpec,
    build_policy,
    needs_experience,
    plugin_names,
    policy_arg,
    policy_names,
    policy_spec,
)

__all__ = ["ENTRY_POINT_GROUP", "POLICY_NAMES", "REFINE_METHODS", "SEARCH_METHODS", "InformationGainCostPolicy",
           "InformationGainPolicy", "KernelQConfig", "LookaheadConfig", "LookaheadPolicy", "TravelEstimate",
           "KernelQPolicy", "Policy", "PolicyParts", "PolicyPluginError", "PolicySpec", "QDiagnostics",
           "RandomPolicy", "action_bounds", "best_indices", "build_policy", "first_best", "make_policy",
           "needs_experience", "pick_best", "plugin_names", "policy_arg", "policy_names", "policy_spec", "uniform_moves",
           "wrap_move"]


def make_policy(name: str, experience: ExperienceBase | None = None,
                observation_model: PredictiveObservationModel | None = None, travel: TravelEstimate | None = None,
                travel_cost_per_rad: float = 0.0, **knobs: Any) -> Policy:
    """A policy by name: ``rl`` (needs ``experience``; ``knobs``: the fields of ``KernelQConfig``; with
    ``travel_cost_per_rad`` > 0 also ``travel``: it prices its moves, ``KernelQPolicy``), ``random``,
    ``info_gain`` (needs ``observation_model``; ``knobs``: ``InformationGainPolicy``'s keywords),
    ``info_gain_cost`` (also ``travel``, the expected travel of moves, and ``travel_cost_per_rad``),
    ``lookahead`` (an observation model; ``travel`` and ``travel_cost_per_rad`` when it prices
    motion; ``knobs``: the fields of ``LookaheadConfig``)."""
    spec = policy_spec(name)  # a built-in or an installed plug-in (.registry); ValueError naming the known
    load = None if experience is None else (lambda: experience)
    return build_policy(spec, PolicyParts(name, observation_model, load, travel, travel_cost_per_rad, knobs=knobs))
