"""``ActiveRecognitionEnv``: one recognition episode of a scenario per Gymnasium episode (docs/gym.md).

- **Observation** (``spaces.Dict``, float32, a fixed-size summary of the belief, Eq. 16-18):
  ``class_probabilities`` (K,), the class probabilities (Eq. 16); ``pose`` (K, n_az) in 1-D or
  (K, n_az, n_el) in 2-D, the belief's particle mass per class and pose cell (:class:`ObservationLayout`:
  ``azimuth_bins`` cells centred on 0, 360 / n_az, ... degrees; ``elevation_bins`` cells over the band). Both
  sum to 1; ``pose`` summed over its pose axes is ``class_probabilities``.
- **Action** (``spaces.Box``, float32, degrees): the relative move ``[d_azimuth]`` or ``[d_azimuth,
  d_elevation]``, azimuth in [-180, 180], elevation in [-w, w] (w the band's width). An action outside the box
  is clipped to it; the target pose is executed with the scenario's motion noise and reflected into the band
  (``PoseSpace.wrap``), as in every environment of the core.
- **Reward**: the scenario's reward (``core.rewards``, ``Pipeline.reward``, action cost included) of the view
  the move led to; reset gives none.
- ``terminated``: the class certainty reached the scenario's threshold; ``truncated``: T_max views without it.
  An episode whose first view (reset) is already certain ends at the first step: it returns ``terminated``
  with reward 0 and executes no move (``info["t"]`` stays 1), as the core episode stops there.
- ``info``: ``t`` (views fused), ``true_class``, ``top_class``, ``certainty``, ``pose_estimate`` (degrees, of
  the top class), ``true_pose`` (degrees), ``travel_rad`` / ``duration_s``: the move's joint-space travel (rad,
  sum over the arm joints and the turntable) and duration at the velocity limits (s) when the scenario names an
  ``arm`` (``core.travel``; the reward then charges ``travel_cost_per_rad`` per radian), else None.

Seeding: ``reset(seed=s)`` seeds the environment's generator (``self.np_random``); each reset draws the true
class (uniform) and an episode seed from it, and the episode's streams (start pose, motion and image noise,
particle filter, renderer) come from that seed through ``core.seeds.episode_seeds``, as in the experiments. The
same seed and the same actions give the same episode. ``options`` may fix ``class_index``, ``start_pose``
(degrees) and ``episode_seed``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from ..assembly import Pipeline, SharedParts
from ..core.episode import EpisodeRun, RenderEnvironment, StepRecord
from ..core.grid import PoseGrid
from ..core.scenario import Scenario
from ..core.seeds import episode_seeds
from ..core.training import random_start_pose
from ..core.types import Belief, PoseSpace

__all__ = ["ENV_ID", "ActiveRecognitionEnv", "ObservationLayout"]

ENV_ID = "avr/ActiveRecognition-v0"
Observation = dict[str, np.ndarray]


@dataclass(frozen=True)
class ObservationLayout:
    """The fixed-size belief summary: class probabilities and the particle mass per (class, pose cell)."""

    n_classes: int
    space: PoseSpace
    azimuth_bins: int = 36
    elevation_bins: int = 7

    def __post_init__(self) -> None:
        if self.n_classes < 1 or self.azimuth_bins < 1 or self.elevation_bins < 1:
            raise ValueError(f"the observation needs >= 1 class, azimuth bin and elevation bin, got {self.n_classes}, "
                             f"{self.azimuth_bins}, {self.elevation_bins}")
        if abs(360.0 / self.azimuth_bins - round(360.0 / self.azimuth_bins, 9)) > 1e-9:
            raise ValueError(f"azimuth_bins must give a cell width in degrees, got {self.azimuth_bins}")

    @property
    def grid(self) -> PoseGrid:
        lo, hi = self.space.elevation_range
        return PoseGrid(self.space, 360.0 / self.azimuth_bins, (hi - lo) / self.elevation_bins)

    @property
    def pose_shape(self) -> tuple[int, ...]:
        return (self.n_classes, *self.grid.shape)

    def observation_space(self) -> spaces.Dict:
        return spaces.Dict({
            "class_probabilities": spaces.Box(0.0, 1.0, (self.n_classes,), np.float32),
            "pose": spaces.Box(0.0, 1.0, self.pose_shape, np.float32)})

    def summarise(self, belief: Belief, grid: PoseGrid | None = None) -> Observation:
        g = grid if grid is not None else self.grid
        w = belief.weights / belief.weights.sum()
        flat = belief.classes * g.size + g.index(belief.poses)
        mass = np.bincount(flat, weights=w, minlength=self.n_classes * g.size).reshape(self.pose_shape)
        probs = np.bincount(belief.classes, weights=w, minlength=self.n_classes)
        return {"class_probabilities": np.clip(probs, 0.0, 1.0).astype(np.float32),
                "pose": np.clip(mass, 0.0, 1.0).astype(np.float32)}


def move_box(space: PoseSpace) -> spaces.Box:
    """The action space: a move in degrees, azimuth in [-180, 180], elevation within +- the band's width."""
    if space.dims == 1:
        return spaces.Box(np.array([-180.0], np.float32), np.array([180.0], np.float32), dtype=np.float32)
    lo, hi = space.elevation_range
    w = hi - lo
    return spaces.Box(np.array([-180.0, -w], np.float32), np.array([180.0, w], np.float32), dtype=np.float32)


class ActiveRecognitionEnv(gymnasium.Env[Observation, np.ndarray]):
    """The recognition task of ``scenario`` (a name or a parameter file) on its ``views`` environment.

    ``overrides``: scenario parameters to replace (``Scenario.replace``); ``cache_dir``: the model and render
    cache (default ``core.cache.default_cache_dir``); ``shared``: renderers and models shared with other
    pipelines (``assembly.SharedParts``); ``azimuth_bins`` / ``elevation_bins``: the observation's pose grid.
    """

    metadata: dict[str, Any] = {"render_modes": []}
    action_space: spaces.Box  # narrower than gymnasium.Env's Space[ActType]: step clips to its low/high

    def __init__(self, scenario: str | Path = "cups", overrides: dict[str, Any] | None = None,
                 cache_dir: str | Path | None = None, shared: SharedParts | None = None,
                 azimuth_bins: int = 36, elevation_bins: int = 7, progress: bool = False) -> None:
        base = Scenario.load(scenario)
        sc = base.replace(**overrides) if overrides else base
        self.pipeline = Pipeline(sc, cache_dir=cache_dir, progress=progress, shared=shared)
        self.scenario = sc
        self.class_names = tuple(self.pipeline.class_names)
        self.layout = ObservationLayout(len(self.class_names), sc.space, int(azimuth_bins), int(elevation_bins))
        self._grid = self.layout.grid
        # gymnasium's stub makes spaces.Dict a Space[dict[str, Space]]; its samples are Observation dicts
        self.observation_space = self.layout.observation_space()  # type: ignore[assignment]
        self.action_space = move_box(sc.space)
        self._renderer = self.pipeline.renderer(sc.background, sc.object_shift_px, "evaluation")
        self._env: RenderEnvironment = self.pipeline.make_environment("views", 0)
        self._obs_model = self.pipeline.observation_model()
        self._filter = self.pipeline.make_filter(0)
        self._termination = self.pipeline.termination()
        self._reward = self.pipeline.reward()
        self._run: EpisodeRun | None = None

    # ------------------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Observation, dict[str, Any]]:
        super().reset(seed=seed)
        opts = dict(options or {})
        k = len(self.class_names)
        class_index = int(self.np_random.integers(k))
        episode_seed = int(self.np_random.integers(2 ** 63 - 1))
        class_index = int(opts.pop("class_index", class_index))
        episode_seed = int(opts.pop("episode_seed", episode_seed))
        start_given = opts.pop("start_pose", None)
        if opts:
            raise ValueError(f"unknown reset option(s) {sorted(opts)}; known: class_index, start_pose, episode_seed")
        if not 0 <= class_index < k:
            raise ValueError(f"class_index must be in [0, {k}), got {class_index}")
        seeds = episode_seeds(episode_seed, n_extra=1)
        start_rng = np.random.default_rng(seeds.start)
        start = random_start_pose(self.scenario.space, start_rng) if start_given is None else \
            np.asarray(start_given, dtype=np.float64).reshape(-1)
        self._env.rng = np.random.default_rng(seeds.environment)
        self._filter.rng = np.random.default_rng(seeds.filter)
        self._renderer.rng = np.random.default_rng(seeds.extra[0])  # noise and object shifts of the views
        self._run = EpisodeRun(self._env, self._obs_model, self._filter, self._termination, class_index, start,
                               reward=self._reward)
        return self._observation(), self._info(self._run.last)

    def step(self, action: np.ndarray) -> tuple[Observation, float, bool, bool, dict[str, Any]]:
        if self._run is None:
            raise RuntimeError("ActiveRecognitionEnv.step called before reset")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != self.action_space.shape:
            raise ValueError(f"the action must have shape {self.action_space.shape} (degrees: "
                             f"{', '.join('d_' + n for n in self.scenario.space.axis_names)}), got {np.shape(action)}")
        a = np.clip(a, self.action_space.low.astype(np.float64), self.action_space.high.astype(np.float64))
        if self._run.done and self._run.t == 1:  # certain at the first view: this step ends it, no move
            return self._observation(), 0.0, True, False, self._info(self._run.last)
        rec = self._run.advance(a)
        terminated = bool(self._run.decision is not None and self._run.decision.reason == "certainty")
        truncated = bool(self._run.done and not terminated)
        reward = 0.0 if rec.reward is None else float(rec.reward)
        return self._observation(), reward, terminated, truncated, self._info(rec)

    # ------------------------------------------------------------------------------ parts
    def _observation(self) -> Observation:
        assert self._run is not None
        return self.layout.summarise(self._run.belief, self._grid)

    def _info(self, rec: StepRecord) -> dict[str, Any]:
        assert self._run is not None
        return {"t": int(rec.t), "true_class": int(self._run.result.class_index), "top_class": int(rec.top_class),
                "certainty": float(rec.certainty), "pose_estimate": np.asarray(rec.pose_estimate, np.float64),
                "true_pose": np.asarray(rec.true_pose, np.float64),
                "travel_rad": rec.travel_rad, "duration_s": rec.duration_s}

    @property
    def episode(self) -> EpisodeRun | None:
        """The core episode of the current Gymnasium episode (its step records, the belief)."""
        return self._run

    def close(self) -> None:
        self.pipeline.close()
        super().close()
