"""The core objects the nodes work with, in one bundle, built by the scenario pipeline.

Each node takes a :class:`Components` (the planner builds one and hands it to every node it hosts) or,
started on its own, loads it from its ``scenario`` parameter. This is the only place where the nodes
meet the core's construction API; the nodes themselves only call the objects' methods.
"""
from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from avr_nodes.core.types import Belief, PoseSpace

log = logging.getLogger(__name__)


@dataclass
class Components:
    """What the graph needs from the core for one scenario."""

    class_names: tuple[str, ...]
    space: PoseSpace
    extractor: Any  # .observe(image) -> observed features
    likelihood: Any  # .log_likelihood(features, classes, poses) -> (M,)
    make_filter: Callable[[np.random.Generator], Any]  # -> ParticleFilter (reset, step, belief)
    make_policy: Callable[[str], Any]  # policy name -> Policy (.select(belief, rng))
    termination: Any  # core.termination.Termination: .check(belief, t) -> TerminationDecision
    episode_start: Callable[[int, int], tuple[int, np.ndarray]]  # (seed, episode) -> (true class, start pose)
    episode_rngs: Callable[[int], dict[str, np.random.Generator]]  # seed -> generators per role
    reward: Any = None  # core.rewards.Reward (belief, terminal, action) -> r, for train mode
    gamma: float = 0.5  # discount of the returns (Eq. 19), for train mode
    save_experience: Callable[[Any], Any] | None = None  # ExperienceBase -> the path recognize runs load it from
    experience_config: dict[str, Any] = field(default_factory=dict)
    view_radius: float = 1.0
    settings: dict[str, Any] = field(default_factory=dict)

    def belief_from(self, data: Any) -> Belief:
        """A core Belief from avr_interfaces.conversions.BeliefData (validated)."""
        if tuple(data.class_names) != self.class_names:
            raise ValueError(f"belief classes {data.class_names} differ from the scenario's {self.class_names}")
        return Belief(data.class_names, data.classes, data.poses, data.weights, self.space).validate()


_CACHE: dict[str, Components] = {}


def load(scenario: str) -> Components:
    """Components for a scenario name or YAML path via the core pipeline (model and experience cached)."""
    if scenario not in _CACHE:
        from avr_nodes.core.scenario import Pipeline, Scenario

        _CACHE[scenario] = from_pipeline(Pipeline(Scenario.load(scenario)))
    return _CACHE[scenario]


def from_pipeline(pipeline: Any) -> Components:  # pragma: no cover - filled in when the pipeline lands
    raise NotImplementedError("the scenario pipeline (avr_nodes.core.scenario) has not landed yet")
