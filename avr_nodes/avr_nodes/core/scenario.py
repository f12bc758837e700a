"""Scenarios (paper section 6) and the cached model / experience pipeline.

A scenario is a ROS 2 parameter file (``/**: {ros__parameters: {...}}``, flat keys) so the same file is
the nodes' ``--params-file``; :class:`Scenario` loads and validates it (errors name the parameter and its
allowed range). ``Scenario.load("cups")`` reads ``avr_nodes/config/cups.yaml`` (source tree, else the
installed ``share/avr_nodes/config``); a path loads that file.

:class:`Pipeline` builds what a run needs and caches the expensive parts in the cache directory
(``$AVR_CACHE_DIR``, else ``$XDG_CACHE_HOME/avr``, else ``~/.cache/avr``):

- ``model()``: the object model (``core.model``), rendered with ``avr_sim.views.ModelViewRenderer``
  on a uniform background, or loaded from ``models/<scenario>_<key>.npz``; the key is a SHA-256 of every
  setting that changes the model (render settings included), so other settings give another file.
- ``experience()``: trained on first use (``core.training``, random moves on noise-added model views,
  uniform background -- the paper trains on the plain images) and saved as
  ``experience/<scenario>_<key>.npz``; the key covers the model checksum and every training setting,
  and the file records them (a mismatched file is refused on load). An explicit ``experience_file`` is
  loaded when it exists (and refused if it does not match) and written only when it does not exist.
- ``make_filter(seed)``, ``make_policy(name)``, ``make_environment(kind="views"|"sim", seed)``,
  ``observation_model()``, ``termination()``, ``reward()``.

Each step says what it does through the ``avr_nodes.core.scenario`` logger.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .experience import FORMAT_VERSION as EXPERIENCE_FORMAT_VERSION
from .experience import ExperienceBase
from .policy import POLICY_NAMES, make_policy
from .types import PoseSpace

log = logging.getLogger(__name__)

SCENARIO_NAMES = ("cups", "figures", "clutter")
OBJECT_SET_CLASSES = {"cups": 4, "figures": 4, "objects10": 10}
FEATURES = ("pca", "wavelet")
LIKELIHOODS = ("gaussian", "gibbs")
EKLS = ("fast", "faithful")
BACKGROUNDS = ("uniform", "mild", "heavy")
ENVIRONMENTS = ("views", "sim")


def default_cache_dir() -> Path:
    """``$AVR_CACHE_DIR``, else ``$XDG_CACHE_HOME/avr``, else ``~/.cache/avr`` (docs/architecture.md): the one
    rule of ``avr_sim.assets``, so the renders and the models share a cache."""
    from avr_sim.assets import default_cache_dir as sim_cache_dir

    return sim_cache_dir()


def config_dir() -> Path:
    """The scenario files: the source tree's ``avr_nodes/config``, else an installed ``share/avr_nodes/config``
    (an install prefix above this file, or one on ``AMENT_PREFIX_PATH``)."""
    here = Path(__file__).resolve()
    src = here.parents[2] / "config"
    if src.is_dir():
        return src
    prefixes = list(here.parents) + [Path(x) for x in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if x]
    for prefix in prefixes:
        share = prefix / "share" / "avr_nodes" / "config"
        if share.is_dir():
            return share
    return src


@dataclass(frozen=True)
class Scenario:
    """One experimental setup (paper section 6); field names are the parameter file's keys."""

    name: str = "custom"
    # object set and views
    object_set: str = "cups"
    dims: int = 1
    image_width: int = 64
    image_height: int = 64
    fov_deg: float = 30.0
    radius: float = 0.40
    fixed_elevation_deg: float = 20.0
    elevation_min_deg: float = 10.0
    elevation_max_deg: float = 80.0
    background: str = "uniform"  # background of the evaluation views (models and training: uniform)
    object_shift_px: float = 0.0  # random object translation of the evaluation views (pixels at 256x256)
    # model (paper 2.2, 3)
    model_azimuth_step_deg: float = 1.0
    model_elevation_step_deg: float = 5.0
    features: str = "pca"
    n_components: int = 10
    wavelet_shift_step_px: int = 0  # wavelet shift search: offsets {-2..2} x step per axis (0: none)
    likelihood: str = "gaussian"
    gibbs_mu: float = 0.0  # 0: calibrated on labelled training views (see Pipeline.gibbs_mu)
    n_noisy: int = 10  # noisy copies per model view for the Eq. 6 statistics
    model_noise_sigma: float = 0.02  # noise of those copies (intensity in [0, 1])
    model_max_shift_px: int = 1
    image_noise_sigma: float = 0.0  # grey levels added to every observed image
    # fusion, reward, learning (paper 4, 5)
    n_particles: int = 1440
    motion_sigma_deg: float = 1.0
    reward: str = "entropy"
    action_cost: float = 0.0
    gamma: float = 0.0
    kernel_width_d: float = 10.0
    q_prior_weight: float = 0.01  # pessimistic pseudo-pair of Q-hat (core.policy.KernelQPolicy); 0: Eq. 22 exactly
    ekl: str = "fast"
    ekl_azimuth_step_deg: float = 1.0
    ekl_elevation_step_deg: float = 5.0
    parzen_bandwidth_deg: float = 0.0  # 0: the spacing of evenly spread particles
    n_train_episodes: int = 10
    t_max: int = 8
    certainty_threshold: float = 0.9
    policy: str = "rl"
    seed: int = 0

    def __post_init__(self) -> None:
        # a float parameter given as an int (YAML 10, --set key=10, replace(key=10)) is stored as a float, so
        # equal settings give equal cache keys (the model file name is a checksum of them)
        for f in fields(self):
            v = getattr(self, f.name)
            if f.type == "float" and isinstance(v, int) and not isinstance(v, bool):
                object.__setattr__(self, f.name, float(v))
        self.validate()

    # ------------------------------------------------------------------------------ validation
    def _err(self, key: str, allowed: str) -> ValueError:
        return ValueError(f"scenario {self.name!r}: parameter {key} = {getattr(self, key)!r} is invalid; "
                          f"allowed: {allowed}")

    def validate(self) -> Scenario:
        def choice(key: str, options: tuple[str, ...]) -> None:
            if getattr(self, key) not in options:
                raise self._err(key, "one of " + ", ".join(options))

        def number(key: str, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
                   integer: bool = False, text: str | None = None) -> None:
            v = getattr(self, key)
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)
            if ok and integer:
                ok = float(v) == int(v)
            if ok and lo is not None:
                ok = v > lo if lo_open else v >= lo
            if ok and hi is not None:
                ok = v <= hi
            if not ok:
                rng = text or (("an integer " if integer else "a number ")
                               + (f"{'>' if lo_open else '>='} {lo}" if lo is not None else "")
                               + (f" and <= {hi}" if hi is not None else ""))
                raise self._err(key, rng)

        choice("object_set", tuple(OBJECT_SET_CLASSES))
        if self.dims not in (1, 2):
            raise self._err("dims", "1 (azimuth) or 2 (azimuth, elevation)")
        number("image_width", 16, 1024, integer=True)
        number("image_height", 16, 1024, integer=True)
        number("fov_deg", 0, 120, lo_open=True)
        number("radius", 0.15, 1.2)
        number("elevation_min_deg", 0, 89)
        number("elevation_max_deg", 0, 89)
        if not self.elevation_min_deg < self.elevation_max_deg:
            raise self._err("elevation_max_deg", f"> elevation_min_deg ({self.elevation_min_deg})")
        number("fixed_elevation_deg", self.elevation_min_deg, self.elevation_max_deg)
        choice("background", BACKGROUNDS)
        number("object_shift_px", 0, 64)
        number("model_azimuth_step_deg", 0, 90, lo_open=True)
        if abs(360.0 / self.model_azimuth_step_deg - round(360.0 / self.model_azimuth_step_deg)) > 1e-6:
            raise self._err("model_azimuth_step_deg", "a step that divides 360 evenly")
        number("model_elevation_step_deg", 0, self.elevation_max_deg - self.elevation_min_deg, lo_open=True)
        choice("features", FEATURES)
        number("n_components", 1, 512, integer=True)
        number("wavelet_shift_step_px", 0, 64, integer=True)
        choice("likelihood", LIKELIHOODS)
        number("gibbs_mu", 0, text="a number >= 0 (0: automatic)")
        number("n_noisy", 0, 1000, integer=True)
        if self.n_noisy == 1:
            raise self._err("n_noisy", "0 (no statistics) or >= 2")
        if self.likelihood == "gaussian" and self.n_noisy < 2:
            raise self._err("n_noisy", ">= 2 noisy copies per view (the gaussian likelihood needs statistics)")
        number("model_noise_sigma", 0, 1)
        number("model_max_shift_px", 0, 64, integer=True)
        number("image_noise_sigma", 0, 255)
        number("n_particles", 1, integer=True)
        k = OBJECT_SET_CLASSES[self.object_set]
        if self.n_particles < k:
            raise self._err("n_particles", f"an integer >= the number of classes ({k})")
        number("motion_sigma_deg", 0, 90)
        from .rewards import REWARDS

        choice("reward", tuple(REWARDS))
        number("action_cost", 0)
        number("gamma", 0, 1)
        number("kernel_width_d", 0, lo_open=True, text="a number > 0 (the kernel width D of Eq. 31)")
        number("q_prior_weight", 0, 1, text="a number in [0, 1] (0: the paper's Eq. 22 without a prior pseudo-pair)")
        choice("ekl", EKLS)
        number("ekl_azimuth_step_deg", 0, 90, lo_open=True)
        if abs(360.0 / self.ekl_azimuth_step_deg - round(360.0 / self.ekl_azimuth_step_deg)) > 1e-6:
            raise self._err("ekl_azimuth_step_deg", "a step that divides 360 evenly")
        number("ekl_elevation_step_deg", 0, lo_open=True)
        if self.dims == 2:
            n = (self.elevation_max_deg - self.elevation_min_deg) / self.ekl_elevation_step_deg
            if abs(n - round(n)) > 1e-6:
                raise self._err("ekl_elevation_step_deg", "a step that divides the elevation band evenly")
        number("parzen_bandwidth_deg", 0, 90, text="a number in [0, 90] (0: automatic)")
        number("n_train_episodes", 1, integer=True, text="an integer >= 1 (N_R, training episodes per class)")
        number("t_max", 1, integer=True, text="an integer >= 1 (T_max, views per episode)")
        number("certainty_threshold", 1.0 / k, 1.0, lo_open=True,
               text=f"a number in (1/k, 1] = ({1.0 / k:.4g}, 1] for k={k} classes")
        choice("policy", POLICY_NAMES)
        number("seed", 0, integer=True)
        return self

    # ------------------------------------------------------------------------------ files
    @classmethod
    def from_params(cls, params: Mapping[str, Any], name: str = "custom", source: str = "<dict>") -> Scenario:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(params) - known)
        if unknown:
            raise ValueError(f"{source}: unknown scenario parameter(s) {', '.join(unknown)}; known: "
                             f"{', '.join(sorted(known - {'name'}))}")
        values = dict(params)
        values.setdefault("name", name)
        try:  # floats given as ints become floats in __post_init__
            return cls(**values)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from exc

    @classmethod
    def load(cls, name_or_path: str | os.PathLike[str]) -> Scenario:
        """A scenario by name (``cups``, ``figures``, ``clutter``) or from a parameter file path."""
        text = str(name_or_path)
        path = config_dir() / f"{text}.yaml" if text in SCENARIO_NAMES else Path(text)
        if not path.is_file():
            raise FileNotFoundError(f"scenario file {path} does not exist; give one of {', '.join(SCENARIO_NAMES)} "
                                    "or the path of a ROS 2 parameter file")
        try:
            data = yaml.safe_load(path.read_text())
        except yaml.YAMLError as exc:
            raise ValueError(f"scenario file {path} is not valid YAML: {exc}") from exc
        if not isinstance(data, dict) or "/**" not in data or not isinstance(data["/**"], dict) \
                or not isinstance(data["/**"].get("ros__parameters"), dict):
            raise ValueError(f"scenario file {path} must be a ROS 2 parameter file: "
                             "'/**: {ros__parameters: {key: value, ...}}'")
        params = data["/**"]["ros__parameters"]
        return cls.from_params(params, name=path.stem, source=str(path))

    def to_params(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "name"}

    def save(self, path: str | os.PathLike[str]) -> Path:
        p = Path(path)
        p.write_text(yaml.safe_dump({"/**": {"ros__parameters": self.to_params()}}, sort_keys=False))
        return p

    def replace(self, **overrides: Any) -> Scenario:
        """A validated copy with some parameters changed (unknown names are an error)."""
        known = {f.name for f in fields(self)}
        bad = sorted(set(overrides) - known)
        if bad:
            raise ValueError(f"unknown scenario parameter(s) {', '.join(bad)}")
        return dataclasses.replace(self, **overrides)

    # ------------------------------------------------------------------------------ derived
    @property
    def space(self) -> PoseSpace:
        return PoseSpace(self.dims, (float(self.elevation_min_deg), float(self.elevation_max_deg)))

    @property
    def n_classes(self) -> int:
        return OBJECT_SET_CLASSES[self.object_set]

    def model_azimuths(self) -> np.ndarray:
        n = int(round(360.0 / self.model_azimuth_step_deg))
        return np.arange(n) * self.model_azimuth_step_deg

    def model_elevations(self) -> np.ndarray | None:
        if self.dims == 1:
            return None
        lo, hi = self.elevation_min_deg, self.elevation_max_deg
        n = int(np.floor((hi - lo) / self.model_elevation_step_deg + 1e-9)) + 1
        return lo + np.arange(n) * self.model_elevation_step_deg

    def wavelet_shifts(self) -> tuple[tuple[int, int], ...]:
        s = int(self.wavelet_shift_step_px)
        if s == 0:
            return ((0, 0),)
        return tuple((dy * s, dx * s) for dy in range(-2, 3) for dx in range(-2, 3))

    def bandwidth(self) -> float:
        from .ekl import default_bandwidth

        if self.parzen_bandwidth_deg > 0:
            return float(self.parzen_bandwidth_deg)
        return default_bandwidth(self.space, self.n_particles, self.n_classes)


def _key(payload: Mapping[str, Any]) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()


class Pipeline:
    """Model, experience base, filter, policies and environments of one scenario (cached)."""

    def __init__(self, scenario: Scenario, cache_dir: str | os.PathLike[str] | None = None, progress: bool = True,
                 experience_file: str | os.PathLike[str] | None = None,
                 model_file: str | os.PathLike[str] | None = None) -> None:
        self.scenario = scenario
        self.cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        self.progress = progress
        self.experience_file = Path(experience_file) if experience_file is not None else None
        self.model_file = Path(model_file) if model_file is not None else None
        self._renderers: dict[tuple, Any] = {}
        self._model: Any = None
        self._obs: Any = None
        self._experience: ExperienceBase | None = None
        self._gibbs_mu: float | None = None

    # ------------------------------------------------------------------------------ rendering
    def renderer(self, background: str = "uniform", object_shift_px: float = 0.0) -> Any:
        """A model-view renderer (one pybullet client per distinct setting, reused)."""
        key = (background, float(object_shift_px))
        if key not in self._renderers:
            from avr_sim.views import ModelViewRenderer

            s = self.scenario
            self._renderers[key] = ModelViewRenderer(
                s.object_set, width=s.image_width, height=s.image_height, fov_deg=s.fov_deg, radius=s.radius,
                background=background, cache_dir=self.cache_dir, fixed_elevation=s.fixed_elevation_deg,
                elevation_range=(s.elevation_min_deg, s.elevation_max_deg), object_shift_px=object_shift_px,
                seed=s.seed)
        return self._renderers[key]

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()

    @property
    def class_names(self) -> tuple[str, ...]:
        if self._model is not None:
            return tuple(self._model.class_names)
        from avr_sim.objects import object_set

        return tuple(object_set(self.scenario.object_set).class_names)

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
        return out

    def _model_build_args(self) -> dict[str, Any]:
        """The arguments of ``build_model`` besides the renderer, grid and progress: one place for building
        the model and for checking a model file against what would be built."""
        s = self.scenario
        return dict(extractor=self._new_extractor(), n_components=s.n_components, n_noisy=s.n_noisy,
                    noise_sigma=s.model_noise_sigma, max_shift=s.model_max_shift_px,
                    settings=dict(self.model_settings(), render=self.renderer().settings()))

    def expected_model_inputs(self) -> dict[str, Any]:
        """The inputs (``core.model.model_inputs``) of the model this scenario builds, code versions included."""
        from .model import build_inputs

        s = self.scenario
        return build_inputs(self.renderer().class_names, s.space, s.model_azimuths(), s.model_elevations(),
                            seed=s.seed, **self._model_build_args())

    def model_path(self) -> Path:
        """The explicit ``model_file``, else the cache file keyed by the checksum of the expected inputs (so a
        change of settings or of how the statistics are estimated builds a new file, never reuses a stale one)."""
        if self.model_file is not None:
            return self.model_file
        from .model import model_checksum

        key = model_checksum(self.expected_model_inputs())
        return self.cache_dir / "models" / f"{self.scenario.name}_{key[:20]}.npz"

    def model(self) -> Any:
        """The object model: loaded from the cache when present, else built (and cached)."""
        if self._model is not None:
            return self._model
        from .model import ObjectModel, build_model

        path = self.model_path()
        s = self.scenario
        renderer = self.renderer()
        if path.is_file():
            # The file must be what this scenario would build (object set, grid, features, statistics and
            # render settings, code versions): another scenario's file is refused, never used or overwritten.
            log.info("loading the object model of scenario %s from %s", s.name, path)
            self._model = ObjectModel.load(path, expected_inputs=self.expected_model_inputs())
            return self._model
        log.info("building the object model of scenario %s (%s, %d classes, %s features); it will be cached in %s",
                 s.name, s.object_set, len(renderer.class_names), s.features, path)
        model = build_model(renderer.render, renderer.class_names, s.space, s.model_azimuths(),
                            s.model_elevations(), rng=s.seed, progress=self.progress, **self._model_build_args())
        model.save(path, overwrite=self.model_file is None)
        self._model = model
        return model

    def _new_extractor(self) -> Any:
        from .features import PCAFeatures, WaveletFeatures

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
        from .likelihood import estimate_gibbs_mu
        from .training import random_start_pose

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

    def observation_model(self) -> Any:
        """The likelihood (it owns the feature extractor): observe(image), log_likelihood, expected_features."""
        if self._obs is None:
            from .likelihood import GaussianLikelihood, GibbsLikelihood

            model = self.model()
            if self.scenario.likelihood == "gaussian":
                self._obs = GaussianLikelihood(model)
            else:
                self._obs = GibbsLikelihood(model, self.gibbs_mu())
        return self._obs

    # ------------------------------------------------------------------------------ run-time objects
    def make_filter(self, seed: int | np.random.Generator | None = None) -> Any:
        from .fusion import ParticleFilter

        s = self.scenario
        return ParticleFilter(self.class_names, s.space, s.n_particles, motion_sigma=s.motion_sigma_deg,
                              rng=s.seed if seed is None else seed)

    def termination(self) -> Any:
        from .termination import Termination

        return Termination(self.scenario.certainty_threshold, self.scenario.t_max, n_classes=self.scenario.n_classes)

    def reward(self) -> Any:
        from .rewards import make_reward

        s = self.scenario
        params: dict[str, Any] = {}
        if s.reward == "entropy":
            params = {"azimuth_step": s.ekl_azimuth_step_deg,
                      "elevation_step": s.ekl_elevation_step_deg if s.dims == 2 else None}
        return make_reward(s.reward, action_cost=s.action_cost, **params)

    def make_environment(self, kind: str = "views", seed: int | np.random.Generator | None = None,
                         training: bool = False) -> Any:
        """``views``: model views (uniform background for training, the scenario's otherwise) with motion
        and image noise; ``sim``: the pybullet arm simulator (``avr_sim.simulator.Simulator``)."""
        from .episode import RenderEnvironment

        s = self.scenario
        rng = s.seed if seed is None else seed
        if kind == "views":
            bg = "uniform" if training else s.background
            shift = 0.0 if training else s.object_shift_px
            return RenderEnvironment(self.renderer(bg, shift).render, self.class_names, s.space,
                                     motion_sigma=s.motion_sigma_deg, rng=rng, image_noise_sigma=s.image_noise_sigma)
        if kind == "sim":
            from avr_sim.simulator import Simulator

            return Simulator(object_set=s.object_set, dims=s.dims, space=s.space, width=s.image_width,
                             height=s.image_height, fov_deg=s.fov_deg, radius=s.radius, background=s.background,
                             image_noise_sigma=s.image_noise_sigma, fixed_elevation=s.fixed_elevation_deg,
                             elevation_range=(s.elevation_min_deg, s.elevation_max_deg),
                             motion_sigma_deg=s.motion_sigma_deg, object_shift_px=s.object_shift_px,
                             cache_dir=self.cache_dir, seed=rng if isinstance(rng, int) else s.seed, rng=rng)
        raise ValueError(f"unknown environment kind {kind!r}; known: {', '.join(ENVIRONMENTS)}")

    # ------------------------------------------------------------------------------ experience
    def experience_config(self) -> dict[str, Any]:
        s = self.scenario
        return {"format_version": EXPERIENCE_FORMAT_VERSION, "model_checksum": self.model().checksum,
                "likelihood": s.likelihood, "gibbs_mu": s.gibbs_mu, "reward": s.reward,
                "action_cost": s.action_cost, "gamma": s.gamma, "n_train_episodes": s.n_train_episodes,
                "t_max": s.t_max, "certainty_threshold": s.certainty_threshold, "n_particles": s.n_particles,
                "motion_sigma_deg": s.motion_sigma_deg, "image_noise_sigma": s.image_noise_sigma,
                "ekl_azimuth_step_deg": s.ekl_azimuth_step_deg, "seed": s.seed}

    def experience_path(self) -> Path:
        if self.experience_file is not None:
            return self.experience_file
        return self.cache_dir / "experience" / f"{self.scenario.name}_{_key(self.experience_config())[:20]}.npz"

    def experience(self) -> ExperienceBase:
        """The experience base: loaded when cached (refused if it does not match), else trained and saved."""
        if self._experience is not None:
            return self._experience
        config = self.experience_config()
        path = self.experience_path()
        if path.is_file():
            log.info("loading the experience base of scenario %s from %s", self.scenario.name, path)
            self._experience = ExperienceBase.load(path, expected_config=config)
            return self._experience
        from .training import train_experience

        s = self.scenario
        log.info("training the experience base of scenario %s: %d episodes per class x %d classes, T_max=%d, "
                 "reward %s, gamma %g; it will be saved to %s", s.name, s.n_train_episodes, s.n_classes, s.t_max,
                 s.reward, s.gamma, path)
        seeds = np.random.SeedSequence([s.seed, 1]).spawn(3)
        base = train_experience(self.make_environment("views", np.random.default_rng(seeds[0]), training=True),
                                self.observation_model(), self.make_filter(np.random.default_rng(seeds[1])),
                                self.reward(), self.termination(), s.n_train_episodes, s.gamma,
                                np.random.default_rng(seeds[2]), config=config, progress=self.progress)
        base.save(path)
        # use the saved file's contents (float32 particles), so a run that trains and a run that loads the
        # cache make the same decisions
        self._experience = ExperienceBase.load(path, expected_config=config)
        return self._experience

    def store_experience(self, base: ExperienceBase) -> Path:
        """Write an experience base trained elsewhere (e.g. ``planner --mode train``) where this scenario loads
        it from (refused, before anything is written, if its configuration is not this scenario's); the next
        ``experience()`` loads the file. Returns the path."""
        want = json.loads(json.dumps(self.experience_config(), sort_keys=True))
        have = json.loads(json.dumps(dict(base.config), sort_keys=True))
        diffs = [f"{k}: base has {have.get(k, '<missing>')!r}, scenario {want[k]!r}" for k in sorted(want)
                 if have.get(k, "<missing>") != want[k]]
        if diffs:
            raise ValueError(f"the experience base does not match scenario {self.scenario.name} ("
                             + "; ".join(diffs) + "); train it with this scenario's parameters")
        path = self.experience_path()
        if path.exists():
            log.warning("replacing the experience base %s", path)
        out = base.save(path)
        self._experience = None
        return out

    def make_policy(self, name: str | None = None, **overrides: Any) -> Any:
        """A policy by name (default: the scenario's): ``rl``, ``random``, ``info_gain``."""
        s = self.scenario
        name = s.policy if name is None else name
        if name == "rl":
            kwargs: dict[str, Any] = {"kernel_width": s.kernel_width_d, "ekl": s.ekl, "bandwidth": s.bandwidth(),
                                      "az_step": s.ekl_azimuth_step_deg, "el_step": s.ekl_elevation_step_deg,
                                      "prior_weight": s.q_prior_weight}
            kwargs.update(overrides)
            return make_policy("rl", experience=self.experience(), **kwargs)
        if name == "info_gain":
            return make_policy("info_gain", observation_model=self.observation_model(), **overrides)
        return make_policy(name, **overrides)
