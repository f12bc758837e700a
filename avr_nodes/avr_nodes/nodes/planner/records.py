"""What the planner keeps of a graph episode: one record per fused view and the episode with its decision.

Graph-level records (what the coordinator heard on the topics), not the core runner's
``avr_nodes.core.episode.StepRecord``/``EpisodeResult``: a step holds the commanded move, the
termination node's verdict and the pose estimate as they came over the wire, and (from the reached
camera poses on ``avr/camera_pose``) the move actually executed: motion noise, and a target that left the
elevation band reflected into it (the one rule, ``core.types.PoseSpace.wrap``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from rclpy.serialization import deserialize_message

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.core.types import Belief


def captured_image(raw: object) -> np.ndarray | None:
    """The pixels of a capture's ``avr/image`` as the planner keeps it (serialized: only its stamp is read on
    arrival), for the episode's plot; None when there is none or it does not decode."""
    if not isinstance(raw, (bytes, bytearray)):
        return None
    try:
        return cv.msg_to_image(deserialize_message(bytes(raw), topics.IMAGE.msg_type))
    except Exception:  # noqa: BLE001 - a plot without that image, not a failed step
        return None


@dataclass
class GraphStep:
    """One view of a graph episode, as the planner received it."""

    t: int  # views fused so far
    move: np.ndarray | None  # the commanded move before this view (degrees); None for the first view
    top_class: str
    certainty: float
    probabilities: np.ndarray
    #: the belief after this view; None once the episode is summarised (``GraphEpisode.drop_beliefs``)
    belief: Belief | None
    pose_estimate: np.ndarray | None
    true_pose: np.ndarray | None
    pose_error: float | None
    stamp: int
    reward: float | None = None  # train mode: r of the move that led to this view
    #: the move actually executed before this view: the reached pose minus the previous one (azimuth in
    #: (-180, 180]); None for the first view or without ground truth (filled by ``GraphEpisode.add``)
    executed_move: np.ndarray | None = None
    #: the commanded target (previous reached pose + move) left the elevation band: executed to the reflected pose
    left_band: bool = False
    #: the arm's joint-space travel (rad) and its duration (s) for the move before this view (``avr/travel``; 0 for
    #: the first view); None when nobody reports travel (a driver without it)
    travel_rad: float | None = None
    duration_s: float | None = None
    #: the camera image of this view (``avr/image``, what the feature extractor saw; ``(H, W)`` or ``(H, W, 3)``
    #: uint8), for the episode's plot; None when it did not reach the planner or once plotted
    #: (``GraphEpisode.drop_images``)
    image: np.ndarray | None = None


@dataclass
class GraphEpisode:
    """One episode the planner ran through the graph: its steps and the decision it published."""

    episode: int
    seed: int
    mode: str
    true_class: str | None  # None in recognize mode (operation: no ground truth)
    start_pose: np.ndarray
    steps: list[GraphStep] = field(default_factory=list)
    decision: cv.Decision | None = None

    def add(self, step: GraphStep) -> GraphStep:
        """Append ``step``, with its executed move and ``left_band`` from the reached poses of it and the
        previous step (when both are known and the step follows a move)."""
        prev = self.steps[-1] if self.steps else None
        if prev is not None and step.move is not None and prev.true_pose is not None and step.true_pose is not None:
            assert step.belief is not None  # a step is added with its belief
            space = step.belief.space
            step.executed_move = space.difference(step.true_pose, prev.true_pose)
            step.left_band = not space.contains(prev.true_pose + step.move)
        self.steps.append(step)
        return step

    def drop_beliefs(self) -> None:
        """Keep the summary of every step (classes, certainty, poses, moves) but not its belief (the particle
        set, ~30-60 KB a view), so a long run's memory does not grow with its episodes."""
        for s in self.steps:
            s.belief = None

    def drop_images(self) -> None:
        """Keep no camera image of the episode (once its plot is written, or without plots)."""
        for s in self.steps:
            s.image = None

    @property
    def travel_rad(self) -> float | None:
        """The joint-space travel of the episode's moves until the decision (rad); None unless every view has it."""
        values = [s.travel_rad for s in self.steps]
        return None if not values or any(v is None for v in values) else float(sum(v for v in values if v is not None))

    @property
    def moves(self) -> list[np.ndarray]:
        return [s.move for s in self.steps if s.move is not None]

    @property
    def correct(self) -> bool:
        """The decision is the true class (never, without one: recognize mode)."""
        return self.decision is not None and self.true_class is not None and self.decision.class_name == self.true_class
