"""Episode sources on the core episode runner (``core.episode.run_episode``): ``CoreEpisodeSource`` runs the
parts of a setting, ``PipelineEpisodeSource`` builds them from the scenario pipeline (``avr_nodes.assembly``), one
pipeline per setting, the pipelines sharing their renderers, models and observation models (``PipelinePool``)."""
from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable, Hashable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from avr_nodes.assembly import Pipeline, SharedParts
from avr_nodes.core.angles import wrap_azimuth
from avr_nodes.core.episode import EpisodeResult, ObservationModel, run_episode
from avr_nodes.core.fusion import ParticleFilter, pose_estimates
from avr_nodes.core.likelihood import GibbsLikelihood
from avr_nodes.core.policy import Policy, needs_experience
from avr_nodes.core.protocols import Seeded, SeededEnvironment
from avr_nodes.core.scenario import Scenario
from avr_nodes.core.seeds import episode_seeds
from avr_nodes.core.termination import Termination
from avr_nodes.core.training import (
    TrainingEpisode,
    TrainingParts,
    experience_from_training,
    random_start_pose,
    run_training_episode,
)
from avr_nodes.core.types import PoseSpace
from avr_nodes.core.views import ViewLimits

from .records import EpisodeRecord
from .settings import Setting

if TYPE_CHECKING:
    pass

__all__ = [
    "SCENARIO_KEYS",
    "CoreEpisodeSource",
    "EpisodeParts",
    "MemoRender",
    "PipelineEpisodeSource",
    "PipelinePool",
    "record_from_result",
]


@dataclass
class EpisodeParts:
    """What ``core.episode.run_episode`` needs for one setting (built once per worker and reused).

    ``env`` and ``filter`` are reseeded per episode through their ``rng`` attribute (both core classes
    keep their Generator there); ``reseed`` lists further objects with an ``rng`` attribute to reseed
    (e.g. a renderer that draws image noise).
    """

    env: SeededEnvironment
    observation_model: ObservationModel
    filter: ParticleFilter
    policy: Policy
    termination: Termination
    reseed: tuple[Seeded, ...] = ()


def _pose_error(est: np.ndarray, truth: np.ndarray) -> np.ndarray:
    d = np.abs(np.asarray(est, dtype=np.float64).reshape(-1) - np.asarray(truth, dtype=np.float64).reshape(-1))
    d[0] = np.minimum(wrap_azimuth(d[0]), 360.0 - wrap_azimuth(d[0]))
    return d


def record_from_result(result: EpisodeResult, episode: int, t_max: int) -> EpisodeRecord:
    """An ``EpisodeRecord`` from a ``core.episode.EpisodeResult`` run to T_max.

    ``pose_error``: the error of the pose estimate the system reports (the most probable class's,
    ``StepRecord.pose_estimate``) against the reached pose. ``pose_error_true_class``: that of the
    true class's estimate (``core.fusion.pose_estimates``; needs belief snapshots; NaN once the true
    class has no particles left).
    """
    steps = list(result.steps)
    if len(steps) != t_max:
        raise RuntimeError(f"episode ran {len(steps)} views, expected T_max = {t_max} (run_to_t_max must be set)")
    c = int(result.class_index)
    probs = np.stack([np.asarray(st.class_probabilities, dtype=np.float64) for st in steps])
    probs = probs / probs.sum(axis=1, keepdims=True)
    err = np.stack([_pose_error(st.pose_estimate, st.true_pose) for st in steps])
    err_true = None
    if all(st.belief is not None for st in steps):
        err_true = np.stack([_pose_error(pose_estimates(st.belief)[c], st.true_pose) for st in steps
                             if st.belief is not None])
    moves = np.array([np.asarray(st.action, dtype=np.float64) for st in steps[1:]]).reshape(len(steps) - 1, -1)
    travel = duration = None
    if len(steps) > 1 and all(st.travel_rad is not None for st in steps[1:]):  # an environment with an arm
        travel = np.array([st.travel_rad for st in steps[1:]], dtype=np.float64)
        duration = np.array([st.duration_s for st in steps[1:]], dtype=np.float64)
    return EpisodeRecord(c, int(episode), probs, pose_error=err, moves=moves, pose_error_true_class=err_true,
                         travel_rad=travel, duration_s=duration)


class CoreEpisodeSource:
    """Episodes from ``core.episode.run_episode``; subclasses say how to build the parts of a setting.

    Per episode the ``SeedSequence`` is split into four streams: start pose, environment (motion and
    image noise), particle filter, policy.
    """

    class_names: tuple[str, ...] = ()
    t_max: int = 0
    threshold: float = 0.9
    pose_dims: int = 1
    space: PoseSpace | None = None

    def __init__(self) -> None:
        self._parts: dict[Hashable, EpisodeParts] = {}

    # -- for subclasses
    def build_parts(self, setting: Setting) -> EpisodeParts:
        raise NotImplementedError

    def config(self) -> dict[str, Any]:
        return {}

    def prepare(self, setting: Setting) -> None:
        self.parts(setting)

    # -- the runner
    def parts(self, setting: Setting) -> EpisodeParts:
        key = setting.identity
        if key not in self._parts:
            self._parts[key] = self.build_parts(setting)
        return self._parts[key]

    def start_pose(self, rng: np.random.Generator, limits: ViewLimits | None = None) -> np.ndarray:
        """A uniform start pose (``core.training.random_start_pose``; in the allowed elevation band of ``limits``)."""
        if self.space is None:
            raise RuntimeError(f"{type(self).__name__} has no pose space: set its 'space' before running episodes")
        return random_start_pose(self.space, rng, limits)

    def run(self, setting: Setting, class_index: int, episode: int, seed: np.random.SeedSequence) -> EpisodeRecord:
        parts = self.parts(setting)
        seeds = episode_seeds(seed, n_extra=len(parts.reseed))
        start = self.start_pose(np.random.default_rng(seeds.start), getattr(parts.env, "limits", None))
        parts.env.rng = np.random.default_rng(seeds.environment)
        parts.filter.rng = np.random.default_rng(seeds.filter)
        for obj, ss in zip(parts.reseed, seeds.extra):
            obj.rng = np.random.default_rng(ss)
        result = run_episode(parts.env, parts.observation_model, parts.filter, parts.policy, parts.termination,
                             class_index, start, np.random.default_rng(seeds.policy), run_to_t_max=True,
                             keep_beliefs=True)
        return record_from_result(result, episode, self.t_max)


#: Setting fields -> scenario parameters (core.scenario.Scenario).
SCENARIO_KEYS = {"gamma": "gamma", "kernel_width": "kernel_width_d", "n_train": "n_train_episodes",
                 "n_components": "n_components", "reward": "reward", "background": "background",
                 "train_seed": "train_seed", "between_class": "between_class_components"}
#: the eigenspace keys: a setting that changes one calibrates its own Gibbs mu (Eq. 5) unless --set gives one
EIGENSPACE_KEYS = ("n_components", "between_class_components")
class PipelinePool:
    """The pipelines of one experiment, one per resolved scenario, sharing renderers, object models and
    observation models where their scenarios agree (``assembly.SharedParts``): the settings differ in learning
    parameters, not in the views, so one pybullet client per renderer setting and one model in memory per
    worker serve them all."""

    def __init__(self, cache_dir: str | None = None) -> None:
        self.cache_dir = cache_dir
        self.shared = SharedParts()
        self._pipelines: dict[Hashable, Pipeline] = {}

    def pipeline(self, scenario: Scenario) -> Pipeline:
        key = tuple(sorted(scenario.to_params().items()))
        if key not in self._pipelines:
            self._pipelines[key] = Pipeline(scenario, cache_dir=self.cache_dir, progress=False, shared=self.shared)
        return self._pipelines[key]

    @contextlib.contextmanager
    def use(self, scenario: Scenario) -> Iterator[Pipeline]:
        """The scenario's pipeline (``with pool.use(scenario) as pipe``), its parts shared with the others'."""
        yield self.pipeline(scenario)


class PipelineEpisodeSource(CoreEpisodeSource):
    """The scenario pipeline (``core.scenario.Scenario`` / ``assembly.Pipeline``): each setting is the scenario with
    its parameters replaced (``Scenario.replace``); model and experience bases come from the pipeline's
    cache (built in the main process by ``prepare``). Renderers, models and observation models are shared
    between the settings' pipelines when their settings agree (``PipelinePool``). Evaluation uses the ``views``
    environment (model-view renderer with the scenario's motion noise, image noise, background and object shift).
    """

    def __init__(self, scenario: str, overrides: dict[str, Any] | None = None, cache_dir: str | None = None) -> None:
        super().__init__()
        base = Scenario.load(scenario)
        self.overrides = dict(overrides or {})
        try:
            self.scenario = base.replace(**self.overrides) if self.overrides else base
        except (TypeError, ValueError) as exc:
            raise ValueError(f"--set: {exc}") from exc
        self.cache_dir = cache_dir
        self.space = self.scenario.space
        self.t_max = int(self.scenario.t_max)
        self.threshold = float(self.scenario.certainty_threshold)
        self.pose_dims = int(self.scenario.dims)
        self.pool = PipelinePool(cache_dir)
        self._memo: dict[int, MemoRender] = {}
        self._training: dict[str, TrainingParts] = {}
        with self.pipeline(Setting("random")) as pipe:
            self.class_names = tuple(pipe.class_names)

    def config(self) -> dict[str, Any]:
        out: dict[str, Any] = {"scenario": self.scenario.name, "parameters": self.scenario.to_params(),
                               "overrides": self.overrides, "environment": "views",
                               "setting_to_parameter": dict(SCENARIO_KEYS)}
        if self.scenario.likelihood == "gibbs" and self.scenario.gibbs_mu == 0:  # the mu the run calibrated
            with self.pipeline(Setting("random")) as pipe:
                out["gibbs_mu_calibrated"] = pipe.gibbs_mu()
        return out

    def setting_config(self, setting: Setting) -> dict[str, Any]:
        """What the setting resolved beyond its parameters: the Gibbs mu it calibrated for an eigenspace of its own."""
        sc = self.scenario_for(setting)
        own = any(getattr(sc, k) != getattr(self.scenario, k) for k in EIGENSPACE_KEYS)
        if sc.likelihood != "gibbs" or sc.gibbs_mu != 0 or not own:
            return {}
        with self.pipeline(setting) as pipe:  # the shared likelihood of that eigenspace holds the mu it calibrated
            obs = pipe.observation_model()
        return {"gibbs_mu_calibrated": float(obs.mu)} if isinstance(obs, GibbsLikelihood) else {}

    def canonical(self, setting: Setting) -> Hashable:
        """Settings with the same policy and resolved scenario parameters are the same run."""
        scenario = self.scenario_for(setting)
        params = scenario.to_params()
        params.pop("train_seed", None)  # the training seed as it resolves (-1: the scenario's)
        if not needs_experience(setting.policy):  # learning parameters do not change a policy without a base
            for k in ("gamma", "kernel_width_d", "n_train_episodes", "reward", "action_cost"):
                params.pop(k, None)
        else:
            params["training_seed"] = scenario.training_seed
        return (setting.policy, tuple(sorted(params.items())))

    def train_seed_of(self, setting: Setting) -> int | None:
        """The training seed of the setting's experience base (rl; None: a baseline, none)."""
        return self.scenario_for(setting).training_seed if needs_experience(setting.policy) else None

    def scenario_for(self, setting: Setting) -> Scenario:
        """The scenario of the setting. A setting with an eigenspace of its own (N_c, between-class components) and a
        Gibbs likelihood calibrates its own mu (``gibbs_mu: 0``): the scenario's mu belongs to the scenario's N_c
        (figures: 0.0264 for N_c = 20, near chance at N_c = 5), unless ``--set gibbs_mu=...`` fixed one."""
        changes: dict[str, Any] = {SCENARIO_KEYS[k]: v for k, v in setting.params().items()}
        if (self.scenario.likelihood == "gibbs" and "gibbs_mu" not in self.overrides
                and any(k in changes and changes[k] != getattr(self.scenario, k) for k in EIGENSPACE_KEYS)):
            changes["gibbs_mu"] = 0.0
        return self.scenario.replace(**changes) if changes else self.scenario

    def pipeline(self, setting: Setting) -> contextlib.AbstractContextManager[Pipeline]:
        """The setting's pipeline (``with source.pipeline(setting) as pipe``), its parts shared with the others'."""
        return self.pool.use(self.scenario_for(setting))

    def prepare(self, setting: Setting) -> None:
        """Build (or load) the model and, for rl, the experience base, so the workers only load them."""
        with self.pipeline(setting) as pipe:
            pipe.observation_model()
            if needs_experience(setting.policy):
                pipe.experience()

    def prepare_model(self, setting: Setting) -> None:
        """Build (or load) the model only (the training episodes' workers load it)."""
        with self.pipeline(setting) as pipe:
            pipe.observation_model()

    def training_needed(self, setting: Setting) -> tuple[int, int, str]:
        """(training episodes per class, training seed, the base's file) when the setting's experience base is
        neither cached nor given; (0, seed, file) otherwise."""
        with self.pipeline(setting) as pipe:
            s, path = pipe.scenario, pipe.experience_path()
            missing = pipe.experience_file is None and not path.is_file()
            return (int(s.n_train_episodes) if missing else 0), int(s.training_seed), str(path)

    def train_episode(self, setting: Setting, class_index: int, episode: int,
                      seed: np.random.SeedSequence) -> TrainingEpisode:
        """One training episode of the setting's base (in a worker; ``core.training.run_training_episode``)."""
        with self.pipeline(setting) as pipe:
            key = str(pipe.experience_path())
            if key not in self._training:
                self._training[key] = pipe.training_parts()
            return run_training_episode(self._training[key], class_index, seed)

    def store_training(self, setting: Setting, episodes: Sequence[TrainingEpisode]) -> None:
        """The setting's experience base from its training episodes (in task order), saved to the cache."""
        with self.pipeline(setting) as pipe:
            s = pipe.scenario
            base = experience_from_training(episodes, pipe.class_names, s.space, s.gamma, pipe.experience_config(),
                                            s.train_returns, pipe.reward().goal)
            pipe.store_experience(base, overwrite=True)

    def build_parts(self, setting: Setting) -> EpisodeParts:
        with self.pipeline(setting) as pipe:
            sc = pipe.scenario
            env = pipe.make_environment("views", 0)
            policy = pipe.make_policy(setting.policy, **({"kernel_width": sc.kernel_width_d}
                                                         if setting.policy == "rl" else {}))
            renderer = pipe.renderer(sc.background, sc.object_shift_px, "evaluation")
            if MemoRender.applies(renderer) and getattr(env, "render_fn", None) == renderer.render:
                key = id(renderer)
                if key not in self._memo:
                    self._memo[key] = MemoRender(renderer.render)
                env.render_fn = self._memo[key]
            return EpisodeParts(env, pipe.observation_model(), pipe.make_filter(0), policy, pipe.termination(),
                                reseed=(renderer,))  # ModelViewRenderer.rng: noise and object shifts


class MemoRender:
    """The last ``size`` images of a deterministic renderer by (class, exact pose): every setting's episode
    (class c, episode e) starts at the same pose (common random numbers), so its first image is drawn once
    per worker, not once per setting. Only exact pose matches hit (later views follow each policy's own
    moves), and only for a renderer without randomness (no object shift, no image noise; the environment's
    own image noise is added after this): the images are the renderer's own bytes, nothing is approximated."""

    def __init__(self, render: Callable[[str, np.ndarray], np.ndarray], size: int = 64) -> None:
        self.render = render
        self._cached = functools.lru_cache(maxsize=int(size))(self._draw)

    def _draw(self, class_name: str, pose: bytes) -> np.ndarray:
        return np.array(self.render(class_name, np.frombuffer(pose, dtype=np.float64).copy()))

    @property
    def hits(self) -> int:
        return self._cached.cache_info().hits

    @property
    def misses(self) -> int:
        return self._cached.cache_info().misses

    @staticmethod
    def applies(renderer: object) -> bool:
        return (float(getattr(renderer, "max_shift", 1.0)) == 0.0
                and float(getattr(renderer, "image_noise_sigma", 1.0)) == 0.0)

    def __call__(self, class_name: str, pose: np.ndarray) -> np.ndarray:
        return self._cached(str(class_name), np.asarray(pose, dtype=np.float64).tobytes()).copy()
