"""The composition root: what a run of one scenario needs, built from the core and the simulator (cached).

:class:`Pipeline` joins the ROS-free core (``avr_nodes.core``) and the simulation package (found by entry point,
``avr_nodes.simulation``, when something is rendered or simulated; a clear error says how to build it when it is
missing). It caches the expensive parts in ``core.cache.default_cache_dir`` (``$AVR_CACHE_DIR``, else
``$XDG_CACHE_HOME/avr``, else ``~/.cache/avr``): ``model()``, the object model (``core.model``) rendered with the
simulation package's model-view renderer on a uniform background, or loaded from ``models/<scenario>_<key>.npz``
(a SHA-256 of every setting that changes the model, render settings included); ``experience()``, trained on first use (``core.training``, random moves on
noise-added model views, uniform background: the paper trains on the plain images) and saved as
``experience/<scenario>_<key>.npz`` (the key covers the model checksum and every training setting; a mismatched file
is refused on load). An explicit ``experience_file`` is only loaded (a missing one is an error naming how to create
it); ``store_experience`` (``planner --mode train``) never writes over a base without ``overwrite``. Then
``make_filter(seed)``, ``make_policy(name)``, ``make_environment(kind)``, ``observation_model()``, ``reward()``...

Classes: of the object set, a model file or a ``view_set`` (``core.view_sets``, its ``view_set_uses``).
:func:`simulator_settings`: the simulator's parameters. Each step is logged (the ``avr_nodes.assembly`` logger).
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, overload

import numpy as np

from . import simulation
from .core import view_sets
from .core.cache import default_cache_dir
from .core.episode import RenderEnvironment
from .core.experience import ExperienceBase, config_differences, next_version_path
from .core.features import PCAFeatures, WaveletFeatures
from .core.files import check_writable_dir
from .core.fusion import ParticleFilter
from .core.likelihood import GaussianLikelihood, GibbsLikelihood, estimate_gibbs_mu
from .core.model import ModelMismatchError, ObjectModel, model_checksum
from .core.model_build import ModelBuildSettings, build_inputs, build_model
from .core.policy import Policy, PolicyParts, build_policy, policy_spec
from .core.rewards import Reward, make_reward
from .core.scenario import Scenario
from .core.termination import Termination
from .core.training import TrainingParts, random_start_pose, train_experience
from .core.travel import ArmTravel, ExpectedTravel
from .simulation import ModelViews, SimulatorEnvironment

if TYPE_CHECKING:
    from .core.kinematics import ArmKinematics

__all__ = ["ENVIRONMENTS", "Likelihood", "ModelFileMissingError", "Pipeline", "object_set_class_names",
           "simulator_settings"]

log = logging.getLogger(__name__)


class ModelFileMissingError(FileNotFoundError):
    """A scenario's ``model_file`` does not exist; the message names the file and how to build it."""

ENVIRONMENTS = ("views", "sim")
Likelihood = GaussianLikelihood | GibbsLikelihood


def object_set_class_names(name: str) -> tuple[str, ...]:
    """The class names of the simulator's object set ``name`` (ValueError naming the known sets)."""
    return tuple(simulation.object_set(name).class_names)


def simulator_settings(s: Scenario) -> dict[str, Any]:
    """The simulator node's parameters (the simulation package's ``simulator``) that make it render ``s``."""
    return {"object_set": s.object_set, "dims": int(s.dims), "width": int(s.image_width),
            "height": int(s.image_height), "fov_deg": float(s.fov_deg), "radius": float(s.radius),
            "fixed_elevation_deg": float(s.fixed_elevation_deg), "elevation_min_deg": float(s.elevation_min_deg),
            "elevation_max_deg": float(s.elevation_max_deg), "background": s.background,
            "object_shift_px": float(s.object_shift_px), "image_noise_sigma": float(s.image_noise_sigma),
            "motion_sigma_deg": [float(s.motion_sigma_deg)], "seed": int(s.seed),
            **({} if (limits := s.view_limits()) is None else limits.flat_settings())}  # only when limited


def _key(payload: Mapping[str, Any]) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()


#: The scenario parameters a model-view renderer depends on (besides background and object shift).
RENDER_KEYS = ("object_set", "image_width", "image_height", "fov_deg", "radius", "fixed_elevation_deg",
               "elevation_min_deg", "elevation_max_deg", "seed")


def _json_key(value: object) -> str:
    return json.dumps(value, sort_keys=True, default=str)


@dataclass
class SharedParts:
    """Renderers, object models and observation models shared by pipelines whose scenarios agree in the settings
    each depends on (the JSON of them is the key): e.g. one experiment's settings; without one, a pipeline's own."""

    renderers: dict[str, ModelViews] = field(default_factory=dict)
    models: dict[str, ObjectModel] = field(default_factory=dict)
    observation_models: dict[str, Likelihood] = field(default_factory=dict)

    def close(self) -> None:
        """Close every renderer (their pybullet clients)."""
        for r in self.renderers.values():
            r.close()
        self.renderers.clear()


class Pipeline:
    """Model, experience base, filter, policies and environments of one scenario (cached). The parameters that
    depend on the number of classes are checked against the object set's first (ValueError naming the parameter)."""

    def __init__(self, scenario: Scenario, cache_dir: str | os.PathLike[str] | None = None, progress: bool = True,
                 experience_file: str | os.PathLike[str] | None = None,
                 model_file: str | os.PathLike[str] | None = None, shared: SharedParts | None = None) -> None:
        self.scenario = scenario
        self.cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        self.progress = progress
        if experience_file is None and scenario.experience_file:
            experience_file = scenario.experience_file
        self._model_file_given = model_file is None and bool(scenario.model_file)  # the scenario's: load only
        if model_file is None and scenario.model_file:
            model_file = scenario.model_file
        self.experience_file = Path(experience_file) if experience_file is not None else None
        self.model_file = Path(model_file) if model_file is not None else None
        # A model_file of the scenario (taught from recorded views) is all the recognition nodes need: its class
        # names, not the simulator's object set, so a node on a real arm never imports a simulator or pybullet.
        self._file_model: ObjectModel | None = None
        if self._model_file_given and self.model_file is not None and self.model_file.is_file():
            self._file_model = ObjectModel.load(self.model_file)
        file_classes = None if self._file_model is None else tuple(self._file_model.class_names)
        if scenario.view_set:  # photographs with known poses (core.view_sets): its uses read no mesh
            self._object_set_classes = view_sets.pipeline_classes(scenario, file_classes, object_set_class_names)
        else:
            self._object_set_classes = file_classes or object_set_class_names(scenario.object_set)
        scenario.check_classes(self._object_set_classes)
        self.shared = shared if shared is not None else SharedParts()
        self._experience: ExperienceBase | None = None
        self._gibbs_mu: float | None = None
        self._kinematics: ArmKinematics | None = None

    # ------------------------------------------------------------------------------ rendering
    def renderer(self, background: str = "uniform", object_shift_px: float = 0.0,
                 use: str = "model") -> ModelViews | view_sets.NearestViews:
        """A model-view renderer (one pybullet client per distinct setting, reused); or the views the scenario's
        view set gives ``use`` (model, training, evaluation; ``core.view_sets.recorded``)."""
        if (views := view_sets.recorded(self.scenario, use)) is not None:
            return views
        key = _json_key([{k: getattr(self.scenario, k) for k in RENDER_KEYS}, background, float(object_shift_px)])
        if key not in self.shared.renderers:
            s = self.scenario
            self.shared.renderers[key] = simulation.model_view_renderer()(
                s.object_set, width=s.image_width, height=s.image_height, fov_deg=s.fov_deg, radius=s.radius,
                background=background, cache_dir=self.cache_dir, fixed_elevation=s.fixed_elevation_deg,
                elevation_range=(s.elevation_min_deg, s.elevation_max_deg), object_shift_px=object_shift_px,
                seed=s.seed)
        return self.shared.renderers[key]

    def close(self) -> None:
        """Close the renderers (shared ones too: close a shared pipeline set once, at the end)."""
        self.shared.close()

    @property
    def class_names(self) -> tuple[str, ...]:
        """The model's class names once it is built or loaded, else the object set's."""
        model = self.shared.models.get(self._model_key())
        if model is not None:
            return tuple(model.class_names)
        return self._object_set_classes

    # ------------------------------------------------------------------------------ model
    def model_settings(self) -> dict[str, Any]:
        s = self.scenario
        keys = ("object_set", "dims", "image_width", "image_height", "fov_deg", "radius", "fixed_elevation_deg",
                "elevation_min_deg", "elevation_max_deg", "model_azimuth_step_deg", "model_elevation_step_deg",
                "features", "n_components", "wavelet_shift_step_px", "n_noisy", "model_noise_sigma",
                "model_max_shift_px", "seed")
        out: dict[str, Any] = {k: getattr(s, k) for k in keys}
        if s.features == "wavelet":
            out.pop("n_components")
        if s.between_class_components:  # only when used: the keys of the paper's eigenspace are unchanged
            out["between_class_components"] = s.between_class_components
        return out

    def _model_key(self) -> str:
        return _json_key(self.model_settings())

    def model_build_settings(self, render: Mapping[str, Any] | None = None) -> ModelBuildSettings:
        """How this scenario's model is built: one place for building the model and for checking a model file
        against what would be built (a new extractor each time: the build fits it). ``render``: where the views
        come from (default the renderer's settings; ``build_model --from-bag``: the recorded views)."""
        s = self.scenario
        source = dict(self.renderer().settings() if render is None else render)
        return ModelBuildSettings(extractor=self._new_extractor(), n_components=s.n_components, n_noisy=s.n_noisy,
                                  between_class_components=s.between_class_components,
                                  noise_sigma=s.model_noise_sigma, max_shift=s.model_max_shift_px,
                                  checksum_settings=dict(self.model_settings(), render=source))

    def expected_model_inputs(self) -> dict[str, Any]:
        """The inputs (``core.model.model_inputs``) of the model this scenario builds, code versions included."""
        s = self.scenario
        if self._file_model is not None:  # where the file's views came from is not compared (settings.render)
            return build_inputs(self._file_model.class_names, s.space, s.model_azimuths(), s.model_elevations(),
                                self.model_build_settings(render={}), seed=s.seed)
        return build_inputs(self.renderer().class_names, s.space, s.model_azimuths(), s.model_elevations(),
                            self.model_build_settings(), seed=s.seed)

    def model_path(self) -> Path:
        """The explicit ``model_file``, else the cache file keyed by the checksum of the expected inputs (so a
        change of settings or of how the statistics are estimated builds a new file, never reuses a stale one)."""
        if self.model_file is not None:
            return self.model_file
        key = model_checksum(self.expected_model_inputs())
        return self.cache_dir / "models" / f"{self.scenario.name}_{key[:20]}.npz"

    def model(self) -> ObjectModel:
        """The object model: loaded from the cache when present, else built (and cached)."""
        key = self._model_key()
        if key in self.shared.models:
            return self.shared.models[key]
        path = self.model_path()
        s = self.scenario
        if self._model_file_given:
            loaded = self._load_model_file(path)
            self.shared.models[key] = loaded
            return loaded
        renderer = self.renderer()
        if path.is_file():
            # The file must be what this scenario would build (object set, grid, features, statistics and
            # render settings, code versions): another scenario's file is refused, never used or overwritten.
            log.info("loading the object model of scenario %s from %s", s.name, path)
            loaded = ObjectModel.load(path, expected_inputs=self.expected_model_inputs())
            self.shared.models[key] = loaded
            return loaded
        check_writable_dir(path.parent, "the model cache")  # a full or read-only cache: said before the build
        log.info("building the object model of scenario %s (%s, %d classes, %s features); it will be cached in %s",
                 s.name, s.view_set or s.object_set, len(renderer.class_names), s.features, path)
        model = build_model(renderer.render, renderer.class_names, s.space, s.model_azimuths(), s.model_elevations(),
                            settings=self.model_build_settings(), rng=s.seed, progress=self.progress,
                            partial=path.with_name(path.stem + ".partial.npz"))  # Ctrl-C keeps the views rendered
        model.save(path, overwrite=self.model_file is None)
        self.shared.models[key] = model
        return model

    def _load_model_file(self, path: Path) -> ObjectModel:
        """A scenario's ``model_file`` (e.g. ``build_model --from-bag``): loaded, never built; its recorded inputs
        must be what this scenario builds (classes, grid, features, statistics, scenario settings) but where its
        views came from (``settings.render``: a renderer or recorded views). ModelMismatchError names the rest."""
        if not path.is_file():
            raise ModelFileMissingError(
                f"model file {path} (model_file of scenario {self.scenario.name}) does not exist; build it with "
                f"`build_model --from-bag BAG... --scenario {self.scenario.name} --out {path}` (bags from `teach`), "
                "or leave model_file out to render the model")
        log.info("loading the object model of scenario %s from its model_file %s", self.scenario.name, path)
        model = self._file_model if self._file_model is not None and path == self.model_file else ObjectModel.load(path)

        def comparable(inputs: Mapping[str, Any]) -> dict[str, Any]:
            out = json.loads(json.dumps(dict(inputs), sort_keys=True, default=str))
            out.get("settings", {}).pop("render", None)
            return out

        have, want = comparable(model.inputs), comparable(self.expected_model_inputs())
        flat_have = {**{k: v for k, v in have.items() if k != "settings"}, **have.get("settings", {})}
        flat_want = {**{k: v for k, v in want.items() if k != "settings"}, **want.get("settings", {})}
        diffs = [f"{k}: file has {json.dumps(flat_have.get(k))[:60]}, scenario {json.dumps(flat_want.get(k))[:60]}"
                 for k in sorted(set(flat_have) | set(flat_want)) if flat_have.get(k) != flat_want.get(k)]
        if diffs:
            raise ModelMismatchError(f"model file {path} was built for other settings than scenario "
                                     f"{self.scenario.name} (" + "; ".join(diffs) + "); rebuild it with this "
                                     "scenario (build_model --from-bag ... --scenario) or fix the scenario")
        return model

    def _new_extractor(self) -> PCAFeatures | WaveletFeatures:
        s = self.scenario
        return PCAFeatures() if s.features == "pca" else WaveletFeatures(shifts=s.wavelet_shifts())

    def gibbs_mu(self, n_samples: int = 80) -> float:
        """The Gibbs parameter mu (Eq. 5): the scenario's, or (``gibbs_mu: 0``) calibrated on ``n_samples``
        labelled training views at random poses (``estimate_gibbs_mu``, method ``"calibrated"``: the mu that
        gives the true classes the highest mean one-view log posterior; the training views' background and
        image noise, seeded by the scenario seed). A scenario whose observations differ from its training views
        (e.g. cluttered backgrounds) should set a mu calibrated on such views instead (tools/quality/)."""
        if self.scenario.gibbs_mu > 0:
            return float(self.scenario.gibbs_mu)
        if self._gibbs_mu is not None:
            return self._gibbs_mu

        s = self.scenario
        model = self.model()
        env = self.make_environment("views", np.random.default_rng([s.seed, 7]), training=True)
        rng = np.random.default_rng([s.seed, 8])
        classes = [i % model.n_classes for i in range(int(n_samples))]
        images = [env.reset(c, random_start_pose(s.space, rng)) for c in classes]
        mu = estimate_gibbs_mu(model, images, classes, method="calibrated")
        log.info("Gibbs mu for scenario %s: %.4g (calibrated on %d labelled training views; set gibbs_mu to fix it)",
                 s.name, mu, n_samples)
        self._gibbs_mu = mu
        return mu

    def observation_model(self) -> Likelihood:
        """The likelihood (it owns the feature extractor): observe(image), log_likelihood, expected_features."""
        s = self.scenario
        key = _json_key([self.model_settings(), s.likelihood, s.gibbs_mu])
        if key not in self.shared.observation_models:
            model = self.model()
            obs: Likelihood = GaussianLikelihood(model) if s.likelihood == "gaussian" else GibbsLikelihood(
                model, self.gibbs_mu())
            self.shared.observation_models[key] = obs
        return self.shared.observation_models[key]

    # ------------------------------------------------------------------------------ run-time objects
    def make_filter(self, seed: int | np.random.Generator | None = None) -> ParticleFilter:
        s = self.scenario
        return ParticleFilter(self.class_names, s.space, s.n_particles, motion_sigma=s.motion_sigma_deg,
                              rng=s.seed if seed is None else seed)

    def termination(self) -> Termination:
        s = self.scenario
        return Termination(s.certainty_threshold, s.t_max, n_classes=len(self.class_names))

    def reward(self) -> Reward:
        s = self.scenario
        params: dict[str, Any] = {}
        if s.reward == "entropy":
            params = {"azimuth_step": s.ekl_azimuth_step_deg,
                      "elevation_step": s.ekl_elevation_step_deg if s.dims == 2 else None}
        return make_reward(s.reward, action_cost=s.action_cost, travel_cost_per_rad=s.travel_cost_per_rad, **params)

    def travel_model(self) -> ArmTravel | None:
        """The arm that executes the moves (scenario ``arm``; ``core.travel``), a new one per environment (it
        follows one episode's joint configuration); None when the scenario has no arm."""
        s = self.scenario
        if not s.arm:
            return None
        if self._kinematics is None:
            from .core.arm_config import load_arm_config
            from .core.kinematics import ArmKinematics
            self._kinematics = ArmKinematics(load_arm_config(s.arm))
        return ArmTravel(self._kinematics, s.radius, s.fixed_elevation_deg)

    @overload
    def make_environment(self, kind: Literal["views"] = "views", seed: int | np.random.Generator | None = None,
                         training: bool = False) -> RenderEnvironment: ...

    @overload
    def make_environment(self, kind: Literal["sim"], seed: int | np.random.Generator | None = None,
                         training: bool = False) -> SimulatorEnvironment: ...

    def make_environment(self, kind: str = "views", seed: int | np.random.Generator | None = None,
                         training: bool = False) -> RenderEnvironment | SimulatorEnvironment:
        """``views``: model views (uniform background for training, the scenario's otherwise) with motion
        and image noise; ``sim``: the pybullet arm simulator (the simulation package's ``simulator``) with the
        simulator node's settings of this scenario (:func:`simulator_settings`)."""
        s = self.scenario
        rng, use = s.seed if seed is None else seed, "training" if training else "evaluation"
        if kind == "views" and view_sets.uses.serves(s, use):  # recorded views: the view set's test views
            return view_sets.scenario_environment(s, rng, self.travel_model())
        if kind == "views":
            bg = "uniform" if training else s.background
            shift = 0.0 if training else s.object_shift_px
            return RenderEnvironment(self.renderer(bg, shift, use).render, self.class_names, s.space,
                                     motion_sigma=s.motion_sigma_deg, rng=rng, image_noise_sigma=s.image_noise_sigma,
                                     travel=self.travel_model(), limits=s.view_limits())
        if kind == "sim":
            return simulation.simulator()(**simulation.simulator_arguments(simulator_settings(s)),
                                          cache_dir=self.cache_dir, rng=rng)
        raise ValueError(f"unknown environment kind {kind!r}; known: {', '.join(ENVIRONMENTS)}")

    # ------------------------------------------------------------------------------ experience
    def experience_config(self) -> dict[str, Any]:
        """The scenario's training settings for this model (``Scenario.experience_config``; a view set's source)."""
        return {**self.scenario.experience_config(self.model().checksum), **view_sets.experience_key(self.scenario)}

    def default_experience_path(self) -> Path:
        """The cached base: keyed by its experience configuration and the training's seeding (per episode: the
        key says so, so no base trained with the older shared stream is taken for one of today's)."""
        key = _key({**self.experience_config(), "training_seeds": "per_episode"})
        return self.cache_dir / "experience" / f"{self.scenario.name}_{key[:20]}.npz"

    def experience_path(self) -> Path:
        """The base recognize runs load: the explicit ``experience_file``, else the cached one."""
        return self.experience_file if self.experience_file is not None else self.default_experience_path()

    def experience(self) -> ExperienceBase:
        """The experience base: an explicit ``experience_file`` is loaded (it must exist); else the cached base is
        loaded, or trained and saved on first use. A file that does not match is refused."""
        if self._experience is not None:
            return self._experience
        config = self.experience_config()
        path = self.experience_path()
        if path.is_file():
            log.info("loading the experience base of scenario %s from %s", self.scenario.name, path)
            self._experience = ExperienceBase.load(path, expected_config=config)
            return self._experience
        if self.experience_file is not None:
            raise FileNotFoundError(
                f"experience base file {path} does not exist (experience_file is only loaded); create it with "
                f"`planner --scenario {self.scenario.name} --mode train --episodes N --experience-file {path}`, "
                "or leave experience_file out to use the cached base (trained on first use)")
        check_writable_dir(path.parent, "the experience cache")  # a full or read-only cache: said before training
        s = self.scenario
        log.info("training the experience base of scenario %s: %d episodes per class x %d classes, T_max=%d, "
                 "reward %s, gamma %g; it will be saved to %s", s.name, s.n_train_episodes, len(self.class_names),
                 s.t_max, s.reward, s.gamma, path)
        p = self.training_parts()
        base = train_experience(p.env, p.observation_model, p.filter, p.reward, p.termination, s.n_train_episodes,
                                s.gamma, s.training_seed, config=config, progress=self.progress,
                                returns=s.train_returns, reseed=p.reseed)
        base.save(path)
        # use the saved file's contents (float32 particles), so a run that trains and a run that loads the
        # cache make the same decisions
        self._experience = ExperienceBase.load(path, expected_config=config)
        return self._experience

    def training_parts(self) -> TrainingParts:
        """The training episodes' parts (``core.training``; the same anywhere): the renderer reseeded per episode."""
        return TrainingParts(self.make_environment("views", 0, training=True), self.observation_model(),
                             self.make_filter(0), self.reward(), self.termination(),
                             (self.renderer("uniform", 0.0, "training"),))

    def store_experience(self, base: ExperienceBase, overwrite: bool = False) -> Path:
        """Write an experience base trained elsewhere (e.g. ``planner --mode train``); refused, before anything is
        written, if its configuration is not this scenario's. Never over an existing base without ``overwrite``:
        to the explicit ``experience_file`` when it does not exist yet, else to a new versioned file beside the
        base (``<base>.train-NNN.npz``, ``core.experience.next_version_path``); with ``overwrite`` to the
        explicit file, else over the cached base recognize runs load. Returns the path written."""
        diffs = config_differences(base.config, self.experience_config(), "base", "scenario")
        if diffs:
            raise ValueError(f"the experience base does not match scenario {self.scenario.name} ("
                             + "; ".join(diffs) + "); train it with this scenario's parameters")
        target = self.experience_path()
        if not overwrite and (self.experience_file is None or target.exists()):
            target = next_version_path(target)
        elif target.exists():
            log.warning("replacing the experience base %s (overwrite)", target)
        out = base.save(target)
        if out == self.experience_path():
            self._experience = None  # the next experience() loads the new file
        return out

    def make_policy(self, name: str | None = None, **overrides: Any) -> Policy:
        """A policy by name (default: the scenario's): ``rl``, ``random``, ``info_gain``, ``info_gain_cost`` (needs an
        ``arm``), ``lookahead``, or an installed plug-in (``core.policy.registry``, docs/plugins.md); with an arm,
        the policies that price travel (rl, the last two, plug-ins) get the expected travel of moves."""
        s = self.scenario
        name = s.policy if name is None else name
        spec = policy_spec(name)
        arm = self.travel_model() if spec.prices_travel else None
        if arm is None and spec.needs_travel:
            raise ValueError(f"policy {name!r} needs an arm: scenario {s.name} has none (set arm, e.g. "
                             "panda_turntable, and travel_cost_per_rad)")
        priced: dict[str, Any] = {} if arm is None else {"travel": ExpectedTravel(arm),
                                                         "travel_cost_per_rad": s.travel_cost_per_rad}
        if name == "rl":  # the kernel-Q policy's settings (KernelQConfig) from the scenario
            knobs: dict[str, Any] = {"kernel_width": s.kernel_width_d, "ekl": s.ekl,
                                     "bandwidth": s.bandwidth(len(self.class_names)),
                                     "az_step": s.ekl_azimuth_step_deg, "el_step": s.ekl_elevation_step_deg,
                                     "prior_weight": s.q_prior_weight, "distance_scale": s.ekl_distance_scale,
                                     "min_move_deg": s.min_move_deg,
                                     "action_width_deg": s.action_width_deg,
                                     "parzen_table_step": s.ekl_parzen_table_step_deg, **overrides}
        else:
            knobs = {**s.policy_knobs(name), **overrides}
        observed = spec.needs_observation_model or spec.plugin
        parts = PolicyParts(name, self.observation_model() if observed else None,
                            self.experience if spec.needs_experience or spec.plugin else None, **priced,
                            space=s.space, class_names=self.class_names, scenario=s.name, settings=s.to_params(),
                            seed=int(s.seed), knobs=knobs)
        return build_policy(spec, parts)
