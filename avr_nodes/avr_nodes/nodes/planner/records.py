"""What the planner keeps of a graph episode: one record per fused view and the episode with its decision.

Graph-level records (what the coordinator heard on the topics), not the core runner's
``avr_nodes.core.episode.StepRecord``/``EpisodeResult``: a step holds the commanded move, the
termination node's verdict and the pose estimate as they came over the wire.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from avr_interfaces import conversions as cv
from avr_nodes.core.types import Belief


@dataclass
class GraphStep:
    """One view of a graph episode, as the planner received it."""

    t: int  # views fused so far
    move: np.ndarray | None  # the commanded move before this view (degrees); None for the first view
    top_class: str
    certainty: float
    probabilities: np.ndarray
    belief: Belief
    pose_estimate: np.ndarray | None
    true_pose: np.ndarray | None
    pose_error: float | None
    stamp: int
    reward: float | None = None  # train mode: r of the move that led to this view


@dataclass
class GraphEpisode:
    """One episode the planner ran through the graph: its steps and the decision it published."""

    episode: int
    seed: int
    mode: str
    true_class: str
    start_pose: np.ndarray
    steps: list[GraphStep] = field(default_factory=list)
    decision: cv.Decision | None = None

    @property
    def moves(self) -> list[np.ndarray]:
        return [s.move for s in self.steps if s.move is not None]

    @property
    def correct(self) -> bool:
        return self.decision is not None and self.decision.class_name == self.true_class
