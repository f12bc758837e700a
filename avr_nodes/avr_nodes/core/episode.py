"""The episode runner (paper 2.1, Fig. 1): one loop for training, evaluation, experiments and the nodes.

``run_episode`` resets the environment to a class and a start pose, observes, fuses (particle filter),
checks termination, asks the policy for a relative move, executes it (the environment adds the Gaussian
motion noise), and repeats. No ROS.

- The *observation model* turns an image into a per-particle log likelihood: any object with
  ``observe(image) -> features`` and ``log_likelihood(features, classes, poses) -> (M,)`` -- the core's
  ``GibbsLikelihood`` / ``GaussianLikelihood`` are such objects (they own the feature extractor).
  The information-gain policy additionally uses ``expected_features(classes, poses)``.
- The *environment* follows the Environment protocol of docs/architecture.md (``core.protocols``, with the
  observation model's, the filter's, the termination's and the reward's);
  :class:`RenderEnvironment` implements it from any ``render(class_name, pose) -> image`` function
  (a view database, the simulator's model-view renderer, a synthetic renderer in tests).

Step records: ``t`` counts the views fused so far (1 after the first image; the Termination
convention). Step ``t = 1`` has no move. ``reward`` (when a reward function is given) is r_t of the
move that led to the view, computed on the fused belief with ``terminal`` = "class certainty reached"
(the goal of Eq. 32; reaching T_max alone is not the goal). An environment with a ``last_travel``
(``core.travel.Travel``, e.g. ``RenderEnvironment(travel=...)``) reports each move's joint travel and duration:
they are recorded (``StepRecord.travel_rad``, ``duration_s``) and given to a ``rewards.Reward`` (``travel_rad=``,
its ``travel_cost_per_rad`` term).

Reachable views: an environment with an ``allowed_moves()`` method (``RenderEnvironment(limits=...)``, the
simulator with view limits) gives the moves whose target view is reachable (a ``core.views.MoveSet``, or None:
every move); the runner passes it to the policy (``policy.select(belief, rng, allowed=...)``) whenever it is not
None, so every policy, and training's random moves, stay within the reachable views.
"""
from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .fusion import pose_estimates
from .policy.base import Policy
from .protocols import BeliefFilter, Environment, ObservationModel, RewardFunction, TerminationRule
from .rewards import Reward
from .termination import TerminationDecision
from .travel import Travel, TravelModel
from .types import Belief, PoseSpace
from .views import CellViews, MoveSet, ViewLimits

__all__ = ["EpisodeResult", "EpisodeRun", "Environment", "ObservationModel", "RenderEnvironment", "StepRecord", "run_episode"]

log = logging.getLogger(__name__)


class RenderEnvironment:
    """The Environment protocol from a ``render(class_name, pose) -> image`` function.

    ``move(a)`` executes ``a`` plus Gaussian noise ``N(0, motion_sigma)`` per axis (degrees) on the true
    pose (azimuth wrapped, elevation reflected into the band: the one rule of ``PoseSpace.wrap``; a target
    outside the band is reflected, never refused; ``PoseSpace.check_move`` refuses only real faults). ``image_noise_sigma`` (intensity units of
    a uint8 image, default 0) adds Gaussian pixel noise to every returned image. ``rng``: a Generator or
    a seed. ``travel`` (optional, ``core.travel.TravelModel``): the arm that executes the moves; each move's
    joint travel and duration are then ``last_travel`` (None without a travel model, and after reset).

    ``limits`` (optional, ``core.views.ViewLimits``; None or unrestricted limits: every view, and the random
    streams of an environment without them): the cell views the arm may visit (``core.views.CellViews``). The
    poses the environment takes and returns stay relative (object frame); the cell view is the relative pose
    turned by the object's yaw offset. ``reset`` draws that offset (one ``rng.random()`` before anything else) so
    that the start cell view's azimuth is uniform over the allowed azimuths; the relative start pose is the one
    given (its elevation moved to the nearest allowed one when outside the band). ``allowed_moves()`` is the
    ``MoveSet`` from the commanded cell view (None without limits). A move is executed as without limits (noise,
    wrap); a commanded target outside the limits (a caller that ignores the set) is replaced by the nearest
    allowed view, and a reached view outside them (through the motion noise) is moved to the nearest allowed view:
    every view the environment shows lies in the limits.
    """

    def __init__(self, render_fn: Callable[[str, np.ndarray], np.ndarray], class_names: Sequence[str],
                 space: PoseSpace, motion_sigma: float | Sequence[float] = 1.0,
                 rng: np.random.Generator | int | None = None, image_noise_sigma: float = 0.0,
                 travel: TravelModel | None = None, limits: ViewLimits | None = None) -> None:
        self.render_fn = render_fn
        self.class_names = tuple(class_names)
        if not self.class_names:
            raise ValueError("RenderEnvironment needs at least one class name")
        self.space = space
        self.motion_sigma = space.per_axis(motion_sigma, "motion_sigma")
        if not (np.isfinite(image_noise_sigma) and image_noise_sigma >= 0):
            raise ValueError(f"image_noise_sigma must be >= 0, got {image_noise_sigma}")
        self.image_noise_sigma = float(image_noise_sigma)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self._class: int | None = None
        self._pose: np.ndarray | None = None
        self.travel = travel
        self.last_travel: Travel | None = None
        self.limits = None if limits is None or limits.unrestricted else limits
        self.views = None if self.limits is None else CellViews(self.limits, space)

    def _image(self) -> np.ndarray:
        assert self._class is not None and self._pose is not None
        img = np.asarray(self.render_fn(self.class_names[self._class], self._pose.copy()))
        if self.image_noise_sigma > 0:
            noisy = img.astype(np.float64) + self.rng.normal(0.0, self.image_noise_sigma, size=img.shape)
            img = np.clip(np.rint(noisy), 0, 255).astype(np.uint8) if img.dtype == np.uint8 else noisy
        return img

    def reset(self, class_index: int, start_pose: np.ndarray) -> np.ndarray:
        if not 0 <= int(class_index) < len(self.class_names):
            raise ValueError(f"class_index must be in [0, {len(self.class_names)}), got {class_index}")
        self._class = int(class_index)
        self._pose = self.space.wrap(self.space.check_pose(start_pose))
        if self.views is not None:
            self._pose = self.views.start(self._pose, self.rng)
        self.last_travel = None
        if self.travel is not None:
            self.travel.start(self._pose)
        return self._image()

    def move(self, action: np.ndarray) -> np.ndarray:
        if self._pose is None:
            raise RuntimeError("RenderEnvironment.move called before reset")
        a = self.space.check_move(action)
        if self.views is not None:
            a = self.views.command(a)
        noise = self.rng.normal(0.0, 1.0, size=a.shape) * self.motion_sigma
        self._pose = self.space.wrap(self._pose + a + noise)
        if self.views is not None:
            self._pose = self.views.settle(self._pose)
        if self.travel is not None:
            self.last_travel = self.travel.move_to(self._pose)
        return self._image()

    @property
    def true_pose(self) -> np.ndarray:
        if self._pose is None:
            raise RuntimeError("RenderEnvironment.true_pose read before reset")
        return self._pose.copy()

    def allowed_moves(self) -> MoveSet | None:
        """The moves whose target cell view is allowed, from the commanded cell view; None without limits."""
        if self.views is None:
            return None
        if self._pose is None:
            raise RuntimeError("RenderEnvironment.allowed_moves read before reset")
        return self.views.allowed_moves()

    @property
    def cell_view(self) -> np.ndarray:
        """The reached pose as a cell view (the relative pose turned by the yaw offset; the pose without limits)."""
        pose = self.true_pose
        return pose if self.views is None else self.views.cell_view(pose)


@dataclass
class StepRecord:
    t: int  # views fused so far (1 = first image)
    action: np.ndarray | None  # commanded move that led to this view (None for the first view)
    true_pose: np.ndarray  # pose actually reached (ground truth)
    class_probabilities: np.ndarray  # (K,)
    top_class: int
    certainty: float
    pose_estimate: np.ndarray  # (D,) pose estimate of the top class
    reward: float | None = None
    informative: bool = True  # the filter's update flag
    belief: Belief | None = None  # snapshot, when asked for
    travel_rad: float | None = None  # joint travel of the move (rad), when the environment reports it
    duration_s: float | None = None  # its duration at the velocity limits (s)


@dataclass
class EpisodeResult:
    class_index: int
    start_pose: np.ndarray
    steps: list[StepRecord] = field(default_factory=list)
    reason: str = ""  # "certainty", "t_max"

    @property
    def n_views(self) -> int:
        return len(self.steps)

    @property
    def final(self) -> StepRecord:
        return self.steps[-1]

    @property
    def correct(self) -> bool:
        return self.final.top_class == self.class_index

    @property
    def actions(self) -> np.ndarray:
        acts = [s.action for s in self.steps[1:] if s.action is not None]
        d = self.start_pose.size
        return np.array(acts, dtype=np.float64).reshape(-1, d)

    @property
    def rewards(self) -> np.ndarray:
        return np.array([np.nan if s.reward is None else s.reward for s in self.steps[1:]], dtype=np.float64)


class EpisodeRun:
    """One episode step by step: the loop of :func:`run_episode`, for callers that choose the moves themselves
    (``avr_nodes.gym``: an agent's action per step). Construction resets the filter and the environment and
    fuses the first view; ``advance(action)`` executes a move, fuses its view and records the step.

    ``done`` (certainty reached, or T_max) and ``reason`` follow :func:`run_episode`: the episode is over at
    ``t >= t_max``, or at certainty unless ``run_to_t_max``.
    """

    def __init__(self, env: Environment, observation_model: ObservationModel, filter: BeliefFilter,
                 termination: TerminationRule, class_index: int, start_pose: np.ndarray,
                 run_to_t_max: bool = False, reward: RewardFunction | None = None, keep_beliefs: bool = False) -> None:
        self.env = env
        self.observation_model = observation_model
        self.filter = filter
        self.termination = termination
        self.run_to_t_max = bool(run_to_t_max)
        self.reward = reward
        self.keep_beliefs = bool(keep_beliefs)
        start = np.asarray(start_pose, dtype=np.float64).reshape(-1)
        self.result = EpisodeResult(int(class_index), start.copy())
        self.t = 0
        self.done = False
        self.decision: TerminationDecision | None = None
        filter.reset()
        self._view(env.reset(int(class_index), start), None)

    @property
    def belief(self) -> Belief:
        return self.filter.belief

    @property
    def last(self) -> StepRecord:
        return self.result.steps[-1]

    def _view(self, image: np.ndarray, action: np.ndarray | None) -> StepRecord:
        obs = self.observation_model
        features = obs.observe(image)

        def loglik(classes: np.ndarray, poses: np.ndarray, _f: np.ndarray = features) -> np.ndarray:
            return obs.log_likelihood(_f, classes, poses)

        informative = self.filter.step(action, loglik)
        self.t += 1
        belief = self.filter.belief
        decision = self.termination.check(belief, self.t)
        self.decision = decision
        travel = getattr(self.env, "last_travel", None) if action is not None else None
        r = None
        if self.reward is not None and action is not None:
            terminal = decision.reason == "certainty"
            if travel is not None and isinstance(self.reward, Reward):
                r = float(self.reward(belief, terminal, action, travel_rad=travel.joint_rad))
            else:
                r = float(self.reward(belief, terminal, action))
        step = StepRecord(
            t=self.t, action=None if action is None else np.asarray(action, dtype=np.float64).copy(),
            true_pose=np.asarray(self.env.true_pose, dtype=np.float64).copy(),
            class_probabilities=belief.class_probabilities(), top_class=decision.top_class,
            certainty=decision.certainty, pose_estimate=pose_estimates(belief, decision.top_class),
            reward=r, informative=bool(informative), belief=belief if self.keep_beliefs else None,
            travel_rad=None if travel is None else travel.joint_rad, duration_s=None if travel is None else travel.duration_s)
        self.result.steps.append(step)
        if self.t >= self.termination.t_max or (decision.done and not self.run_to_t_max):
            self.result.reason = decision.reason or "t_max"
            self.done = True
        return step

    def allowed_moves(self) -> MoveSet | None:
        """The environment's allowed moves now (its ``allowed_moves()``; None when it has none: every move)."""
        method = getattr(self.env, "allowed_moves", None)
        return None if method is None else method()

    def advance(self, action: np.ndarray) -> StepRecord:
        """Execute ``action`` (a move, degrees), fuse the view it gives and return its step record."""
        if self.done:
            raise RuntimeError(f"the episode is over ({self.result.reason} at t = {self.t}): start a new one")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        return self._view(self.env.move(a), a)


def run_episode(env: Environment, observation_model: ObservationModel, filter: BeliefFilter, policy: Policy,
                termination: TerminationRule, class_index: int, start_pose: np.ndarray, rng: np.random.Generator,
                run_to_t_max: bool = False, reward: RewardFunction | None = None,
                keep_beliefs: bool = False) -> EpisodeResult:
    """Run one episode; see the module docstring. ``filter`` is reset first.

    ``run_to_t_max``: go on to ``termination.t_max`` views even when the class certainty is reached
    (training). ``reward(belief, terminal, action)``: recorded per move. ``keep_beliefs``: keep a belief
    snapshot per step (training needs them). The policy gets the environment's allowed moves
    (``EpisodeRun.allowed_moves``) whenever there are any.
    """
    run = EpisodeRun(env, observation_model, filter, termination, class_index, start_pose,
                     run_to_t_max=run_to_t_max, reward=reward, keep_beliefs=keep_beliefs)
    while not run.done:
        allowed = run.allowed_moves()
        run.advance(policy.select(run.belief, rng) if allowed is None else policy.select(run.belief, rng, allowed=allowed))
    return run.result
