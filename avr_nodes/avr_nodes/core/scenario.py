"""Scenarios (paper section 6): the schema of one experimental setup.

A scenario is a ROS 2 parameter file (``/**: {ros__parameters: {...}}``, flat keys) so the same file is
the nodes' ``--params-file``; :class:`Scenario` loads and validates it (errors name the parameter and its
allowed range). ``Scenario.load("cups")`` reads ``avr_nodes/config/cups.yaml`` (source tree, else the
installed ``share/avr_nodes/config``); a path loads that file.

Each parameter with a plain range or set of choices is one :class:`~avr_nodes.core.params.Param` in
:data:`SCENARIO_PARAMS`; what depends on other parameters (the elevation band, grid steps that must divide
360, the statistics the gaussian likelihood needs) is checked in code. The object sets are the simulator's:
the schema does not know how many classes a set has, so the checks that need the number of classes k
(``n_particles >= k``, ``certainty_threshold`` in (1/k, 1]) are :meth:`Scenario.check_classes`, which the
composition root (``avr_nodes.assembly``) calls with the object set's class names before it builds anything.

What a run builds from a scenario (model, renderer, filter, policy, experience, environments) is
``avr_nodes.assembly.Pipeline``; this module is ROS- and simulator-free.
"""
from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .ekl import default_bandwidth
from .experience import FORMAT_VERSION
from .locations import config_dir
from .params import Param, did_you_mean
from .policy.kernel_q import KernelQConfig
from .policy.registry import POLICY_NAMES, policy_names
from .rewards import GOAL_REWARDS, REWARDS
from .training import TRAIN_RETURNS
from .types import PoseSpace
from .views import ViewLimits

SCENARIO_NAMES = ("cups", "figures", "clutter")
FEATURES = ("pca", "wavelet")
LIKELIHOODS = ("gaussian", "gibbs")
EKLS = ("fast", "faithful")
#: backgrounds of the evaluation views (the simulator renders them; models and training use "uniform")
BACKGROUNDS = ("uniform", "mild", "heavy")
#: what a scenario's view set may serve (``view_set_uses``; core.view_sets.uses)
VIEW_SET_USES = ("model", "training", "evaluation")


#: scenario keys that may name a file (``object_set`` also takes a built-in set's name)
FILE_KEYS = ("object_set", "model_file", "experience_file", "arm", "view_set")
#: file keys whose default (empty) means "the default": left out of :meth:`Scenario.to_params`
OPTIONAL_FILE_KEYS = ("model_file", "experience_file", "arm", "view_set")
#: keys added after the records of the shipped scenarios: left out of :meth:`Scenario.to_params` at their default,
#: so scenarios without them give the same parameters (records, cache keys) as before
OPTIONAL_KEYS = (*OPTIONAL_FILE_KEYS, "travel_cost_per_rad", "view_azimuth_sectors", "view_elevation_band",
                 "train_seed", "lookahead_simulations", "lookahead_depth", "view_set_uses")


def is_file_reference(value: str) -> bool:
    """Whether a scenario value names a file (a path with a directory or a YAML / npz suffix) rather than a
    built-in name such as ``cups``."""
    return "/" in value or os.sep in value or value.endswith((".yaml", ".yml", ".npz"))


def shipped_scenarios() -> tuple[str, ...]:
    """The names of the shipped scenario files (``<config>/<name>.yaml``: the paper's cups, figures, clutter and the
    others beside them, e.g. figures_cost), the paper's first."""
    found = sorted(p.stem for p in config_dir().glob("*.yaml"))
    return (*[n for n in SCENARIO_NAMES if n in found], *[n for n in found if n not in SCENARIO_NAMES])


def scenario_file(name_or_path: str | os.PathLike[str]) -> Path:
    """The parameter file of a shipped scenario's name (``shipped_scenarios``) or the path itself."""
    text = str(name_or_path)
    if text in SCENARIO_NAMES or (text and not is_file_reference(text) and text in shipped_scenarios()):
        return config_dir() / f"{text}.yaml"
    return Path(text)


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
    between_class_components: int = 0  # of the N_c rows, this many between-class directions (0: Eq. 1 as in the paper)
    wavelet_shift_step_px: int = 0  # wavelet shift search: offsets {-2..2} x step per axis (0: none)
    likelihood: str = "gaussian"
    gibbs_mu: float = 0.0  # 0: calibrated on labelled training views (see avr_nodes.assembly.Pipeline.gibbs_mu)
    n_noisy: int = 10  # noisy copies per model view for the Eq. 6 statistics
    model_noise_sigma: float = 0.02  # noise of those copies (intensity in [0, 1])
    model_max_shift_px: int = 1
    image_noise_sigma: float = 0.0  # grey levels added to every observed image
    # fusion, reward, learning (paper 4, 5)
    n_particles: int = 1440
    motion_sigma_deg: float = 1.0
    reward: str = "entropy"
    action_cost: float = 0.0
    # reward units per radian of joint travel of a move (core.travel; needs an arm); 0: none
    travel_cost_per_rad: float = 0.0
    gamma: float = 0.0
    kernel_width_d: float = 20.0  # in the EKL unit below (tenths of a nat by default; the paper's 2..50)
    # pessimistic pseudo-pair of Q-hat; 0: Eq. 22 exactly. The one default is the policy's (KernelQConfig)
    q_prior_weight: float = KernelQConfig.prior_weight
    ekl: str = "fast"
    ekl_azimuth_step_deg: float = 1.0
    ekl_elevation_step_deg: float = 5.0
    parzen_bandwidth_deg: float = 0.0  # 0: the spacing of evenly spread particles
    # the unit of D: Eq. 31 sees the EKL distances in units of 1/this nat (10: D in tenths of a nat; 1: nats)
    ekl_distance_scale: float = 10.0
    # the shortest move the learned policy considers, degrees (0: every move; for a priced policy)
    min_move_deg: float = 0.0
    # faithful EKL only (1-D): its Parzen densities tabulated at this step, degrees (0: exact sums; core.ekl.faithful)
    ekl_parzen_table_step_deg: float = 0.0
    # the width of the learned policy's kernel over the move, degrees (0: none, Eq. 22; core.policy.kernel_q)
    action_width_deg: float = 0.0
    # the look-ahead policy's budget (core.policy.lookahead): simulations per decision and moves
    # per simulation
    lookahead_simulations: int = 128
    lookahead_depth: int = 2
    n_train_episodes: int = 10
    # where a training episode ends (core.training): at the class certainty, rewards by their shortfall; t_max: every view
    train_returns: str = "terminal_shortfall"
    t_max: int = 8
    certainty_threshold: float = 0.9
    policy: str = "rl"
    seed: int = 0
    # the experience base's training seed (core.training.training_seed); -1: seed
    train_seed: int = -1
    # files (empty: the default). model_file: a model built elsewhere (build_model --from-bag) used instead of
    # rendering one; experience_file: the experience base to load (it must exist) instead of the cached one.
    model_file: str = ""
    experience_file: str = ""
    # the arm that executes the moves (core.arm_config: a shipped name such as panda_turntable, or a file); the
    # views environment then reports each move's joint travel and duration (core.travel). Empty: no arm, no travel
    arm: str = ""
    # photographs with known poses instead of an object set (core.view_sets: a COIL folder or a manifest): classes,
    # model views and episode views come from it, no object set or mesh is read. Empty: the object set
    view_set: str = ""
    # what the view set serves (core.view_sets.uses); a use left out renders the object set. A list in a file
    view_set_uses: tuple[str, ...] = VIEW_SET_USES
    # the reachable cell views (core.views.ViewLimits; docs/views.md): azimuth sectors [[lo, hi], ...] in the
    # workcell frame (empty: every azimuth) and an elevation band [lo, hi] (empty: the pose space's band). With
    # either set, the environments draw the object's yaw per episode and every policy and training move stays in
    # the views. Tuples here (hashable); lists in a file.
    view_azimuth_sectors: tuple[tuple[float, float], ...] = ()
    view_elevation_band: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        # a float parameter given as an int (YAML 10, --set key=10, replace(key=10)) is stored as a float, so
        # equal settings give equal cache keys (the model file name is a checksum of them)
        for f in fields(self):
            v = getattr(self, f.name)
            if f.type == "float" and isinstance(v, int) and not isinstance(v, bool):
                object.__setattr__(self, f.name, float(v))
        try:  # lists (a file, --set) become tuples of floats, so equal limits give equal keys
            limits = ViewLimits.from_settings(self.view_azimuth_sectors, self.view_elevation_band)
        except ValueError as exc:
            raise ValueError(f"scenario {self.name!r}: {exc}") from None
        object.__setattr__(self, "view_azimuth_sectors", limits.azimuth_deg)
        object.__setattr__(self, "view_elevation_band", () if limits.elevation_deg is None else limits.elevation_deg)
        uses = self.view_set_uses
        object.__setattr__(self, "view_set_uses", (uses,) if isinstance(uses, str) else tuple(uses))
        self.validate()

    # ------------------------------------------------------------------------------ validation
    def _err(self, key: str, allowed: str) -> ValueError:
        return ValueError(f"scenario {self.name!r}: parameter {key} = {getattr(self, key)!r} is invalid; "
                          f"allowed: {allowed}")

    def _number(self, key: str, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
                integer: bool = False, text: str | None = None) -> None:
        """A range a Param cannot state (an open bound, a bound from another parameter) or whose message
        names what the value means."""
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

    def _choice(self, key: str, options: Sequence[str]) -> None:
        if getattr(self, key) not in options:
            raise self._err(key, "one of " + ", ".join(options))

    def _divides(self, key: str, span: float, what: str) -> None:
        n = span / getattr(self, key)
        if abs(n - round(n)) > 1e-6:
            raise self._err(key, f"a step that divides {what} evenly")

    def validate(self) -> Scenario:
        """Every check that does not need the number of classes (those are :meth:`check_classes`)."""
        owner = f"scenario {self.name!r}"
        for param in SCENARIO_PARAMS.values():
            param.check(getattr(self, param.name), owner)
        if not self.elevation_min_deg < self.elevation_max_deg:
            raise self._err("elevation_max_deg", f"> elevation_min_deg ({self.elevation_min_deg})")
        self._number("fixed_elevation_deg", self.elevation_min_deg, self.elevation_max_deg)
        self._number("model_azimuth_step_deg", 0, 90, lo_open=True)
        self._divides("model_azimuth_step_deg", 360.0, "360")
        self._number("model_elevation_step_deg", 0, self.elevation_max_deg - self.elevation_min_deg, lo_open=True)
        if self.between_class_components and self.features != "pca":
            raise self._err("between_class_components", "0 with wavelet features (an eigenspace option)")
        if self.between_class_components >= self.n_components:
            raise self._err("between_class_components", f"< n_components ({self.n_components}): the eigenspace "
                            "keeps at least one leading eigenvector")
        if self.n_noisy == 1:
            raise self._err("n_noisy", "0 (no statistics) or >= 2")
        if self.likelihood == "gaussian" and self.n_noisy < 2:
            raise self._err("n_noisy", ">= 2 noisy copies per view (the gaussian likelihood needs statistics)")
        self._number("n_particles", 1, integer=True)
        self._number("kernel_width_d", 0, lo_open=True, text="a number > 0 (the kernel width D of Eq. 31)")
        self._choice("ekl", EKLS)
        self._number("ekl_distance_scale", 0, lo_open=True, text="a number > 0 (the unit of D: 1/this nat; 1: nats)")
        self._number("ekl_azimuth_step_deg", 0, 90, lo_open=True)
        self._divides("ekl_azimuth_step_deg", 360.0, "360")
        self._number("ekl_elevation_step_deg", 0, lo_open=True)
        if self.dims == 2:
            self._divides("ekl_elevation_step_deg", self.elevation_max_deg - self.elevation_min_deg,
                          "the elevation band")
        self._number("t_max", 1, integer=True, text="an integer >= 1 (T_max, views per episode)")
        self._choice("policy", POLICY_NAMES if self.policy in POLICY_NAMES else policy_names())  # or a plug-in's
        if self.travel_cost_per_rad > 0 and not self.arm:
            raise self._err("travel_cost_per_rad", "0 without an arm (set arm, e.g. panda_turntable, to count travel)")
        if self.dims == 2 and self.view_elevation_band:
            lo, hi = self.view_elevation_band
            if max(lo, self.elevation_min_deg) > min(hi, self.elevation_max_deg):
                raise self._err("view_elevation_band", f"[] or a band that overlaps the pose space's band "
                                f"[{self.elevation_min_deg}, {self.elevation_max_deg}]")
        if not self.view_set_uses or len(set(self.view_set_uses)) < len(self.view_set_uses) \
                or not set(self.view_set_uses) <= set(VIEW_SET_USES):
            raise self._err("view_set_uses", f"a non-empty list of distinct {', '.join(VIEW_SET_USES)}")
        if not self.view_set and self.view_set_uses != VIEW_SET_USES:  # the uses of no view set: never ignored
            raise ValueError(f"scenario {self.name!r}: view_set_uses = {list(self.view_set_uses)} is set but "
                             "view_set is empty; set view_set (a folder of obj<N>__<angle>.png, or a manifest "
                             ".csv / .yaml), or leave view_set_uses out")
        return self

    def check_classes(self, class_names: Sequence[str]) -> Scenario:
        """The checks that need the number of classes k of the object set (the simulator's, or the model's):
        ``n_particles >= k`` and ``certainty_threshold`` in (1/k, 1] (a threshold <= 1/k would stop at once)."""
        k = len(class_names)
        if k < 1:
            raise ValueError(f"scenario {self.name!r}: object set {self.object_set!r} has no classes")
        if self.n_particles < k:
            raise self._err("n_particles", f"an integer >= the number of classes ({k})")
        self._number("certainty_threshold", 1.0 / k, 1.0, lo_open=True,
                     text=f"a number in (1/k, 1] = ({1.0 / k:.4g}, 1] for k={k} classes")
        return self

    # ------------------------------------------------------------------------------ files
    @classmethod
    def from_params(cls, params: Mapping[str, Any], name: str = "custom", source: str = "<dict>") -> Scenario:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(params) - known)
        if unknown:
            keys = sorted(known - {"name"})
            named = "; ".join(f"'{k}'{did_you_mean(k, keys)}" for k in unknown)
            raise ValueError(f"{source}: unknown scenario parameter(s) {named}; the keys are those of "
                             "avr_nodes/config/cups.yaml and core.scenario.Scenario (docs/your-objects.md)")
        values = dict(params)
        values.setdefault("name", name)
        try:  # floats given as ints become floats in __post_init__
            return cls(**values)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from exc

    @classmethod
    def load(cls, name_or_path: str | os.PathLike[str]) -> Scenario:
        """A scenario by name (``cups``, ``figures``, ``clutter``) or from a parameter file path."""
        path = scenario_file(name_or_path)
        if not path.is_file():
            names = shipped_scenarios()
            raise FileNotFoundError(f"scenario file {path} does not exist{did_you_mean(str(name_or_path), names)}; "
                                    f"give one of {', '.join(names)} or the path of a ROS 2 parameter file")
        try:
            data = yaml.safe_load(path.read_text())
        except yaml.YAMLError as exc:
            raise ValueError(f"scenario file {path} is not valid YAML: {exc}") from exc
        if not isinstance(data, dict) or "/**" not in data or not isinstance(data["/**"], dict) \
                or not isinstance(data["/**"].get("ros__parameters"), dict):
            raise ValueError(f"scenario file {path} must be a ROS 2 parameter file: "
                             "'/**: {ros__parameters: {key: value, ...}}'")
        params = dict(data["/**"]["ros__parameters"])
        for key in FILE_KEYS:  # a relative path in a scenario file is relative to that file
            value = params.get(key)
            if isinstance(value, str) and value and (is_file_reference(value) or key == "view_set") \
                    and not os.path.isabs(value):
                params[key] = str((path.parent / value).resolve())
        return cls.from_params(params, name=path.stem, source=str(path))

    def to_params(self) -> dict[str, Any]:
        """The parameters; the file keys at their default (empty) are left out, so scenarios without them give
        the same parameters (records, cache keys) as before those keys existed."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if f.name != "name" and not (f.name in OPTIONAL_KEYS and getattr(self, f.name) == f.default)}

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
    def training_seed(self) -> int:
        """The seed of the experience base's training episodes: ``train_seed``, or (-1) the
        scenario's ``seed``."""
        return int(self.seed if self.train_seed < 0 else self.train_seed)

    def view_limits(self) -> ViewLimits | None:
        """The reachable cell views of ``view_azimuth_sectors`` / ``view_elevation_band`` (None: every view; the
        elevation band only counts in 2-D)."""
        e = self.view_elevation_band
        limits = ViewLimits(self.view_azimuth_sectors, (e[0], e[1]) if self.dims == 2 and e else None)
        return None if limits.unrestricted else limits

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

    def policy_knobs(self, name: str) -> dict[str, Any]:
        """The scenario's settings of policy ``name`` that ``core.policy.make_policy`` takes as
        knobs: the look-ahead's budget and the termination rule's certainty for ``lookahead``, none
        for the others."""
        if name != "lookahead":
            return {}
        return {"simulations": self.lookahead_simulations, "depth": self.lookahead_depth,
                "threshold": self.certainty_threshold}

    def bandwidth(self, n_classes: int) -> float:
        """The Parzen bandwidth of the EKL densities: the scenario's, or (0) the spacing of ``n_particles``
        particles spread evenly over ``n_classes`` classes (``core.ekl.default_bandwidth``)."""
        if self.parzen_bandwidth_deg > 0:
            return float(self.parzen_bandwidth_deg)
        return default_bandwidth(self.space, self.n_particles, int(n_classes))

    def experience_config(self, model_checksum: str) -> dict[str, Any]:
        """Every setting an experience base of this scenario is trained with (``ExperienceBase.config``; its cache
        key), for the model of ``model_checksum``."""
        return {"format_version": FORMAT_VERSION, "model_checksum": model_checksum,
                "likelihood": self.likelihood, "gibbs_mu": self.gibbs_mu, "reward": self.reward,
                "action_cost": self.action_cost, "gamma": self.gamma, "n_train_episodes": self.n_train_episodes,
                "t_max": self.t_max, "certainty_threshold": self.certainty_threshold, "n_particles": self.n_particles,
                "motion_sigma_deg": self.motion_sigma_deg, "image_noise_sigma": self.image_noise_sigma,
                "ekl_azimuth_step_deg": self.ekl_azimuth_step_deg, "seed": self.seed,
                # a training seed of its own only when not the scenario's (today's bases keep their key)
                **({"train_seed": self.training_seed} if self.training_seed != self.seed else {}),
                # only when not the default, so the bases trained before the keys existed keep their cache key
                # (a base without it is a t_max base: core.experience.CONFIG_DEFAULTS)
                **({} if self.train_returns == "t_max" else {"train_returns": self.train_returns}),
                # the terminal rule's value after the terminal view, only when not 0 (core.rewards.Reward.goal)
                **({"terminal_goal_reward": GOAL_REWARDS[self.reward]}
                   if self.train_returns != "t_max" and GOAL_REWARDS.get(self.reward, 0.0) else {}),
                # pair_travel: the base stores each move's travel (ExperienceBase.travel; bases before it lack it)
                **({"arm": self.arm, "travel_cost_per_rad": self.travel_cost_per_rad, "pair_travel": True}
                   if self.arm else {}),
                # the reachable views the training's moves were drawn from, only when limited (core.views)
                **({"view_limits": limits.to_dict()} if (limits := self.view_limits()) is not None else {})}


def _params() -> dict[str, Param]:
    """One Param per scenario parameter that has a plain range or set of choices (the default is the field's)."""
    rules: dict[str, tuple[str, float | None, float | None, tuple[Any, ...] | None]] = {
        # name: (description, lo, hi, choices)
        "object_set": ("the simulator's object set: a built-in name (cups, figures, objects10) or an object set "
                       "YAML file (the simulation package's object sets; the composition root checks it)", None, None, None),
        "model_file": ("object model file used instead of rendering one (build_model --from-bag); empty: render "
                       "and cache the model", None, None, None),
        "experience_file": ("experience base file to load (it must exist; planner --mode train writes one); empty: "
                            "the cached base, trained on first use", None, None, None),
        "view_set": ("a view set (folder of obj<N>__<angle>.png, or a manifest .csv / .yaml) used instead of the "
                     "object set: no mesh is read (core.view_sets); empty: the object set", None, None, None),
        "dims": ("pose space: 1 (azimuth) or 2 (azimuth, elevation)", None, None, (1, 2)),
        "image_width": ("image width, pixels", 16, 1024, None),
        "image_height": ("image height, pixels", 16, 1024, None),
        "radius": ("camera distance from the hemisphere centre, m", 0.15, 1.2, None),
        "fov_deg": ("vertical field of view of the camera, degrees", 5.0, 120.0, None),
        "fixed_elevation_deg": ("elevation of the 1-D poses, degrees (inside the elevation band)", 0, 89, None),
        "elevation_min_deg": ("lower edge of the elevation band, degrees", 0, 89, None),
        "elevation_max_deg": ("upper edge of the elevation band, degrees", 0, 89, None),
        "background": ("background of the evaluation views (models and training: uniform)", None, None,
                       BACKGROUNDS),
        "object_shift_px": ("random object translation of the evaluation views (pixels at 256x256)", 0, 64, None),
        "features": ("feature extractor (paper 3)", None, None, FEATURES),
        "n_components": ("eigenspace dimension N_c of the pca features", 1, 512, None),
        "between_class_components": ("of the N_c eigenspace rows, how many follow what tells the classes apart at "
                                     "a fixed pose (0: all are Eq. 1's leading eigenvectors)", 0, 511, None),
        "wavelet_shift_step_px": ("wavelet shift search: offsets {-2..2} x step per axis (0: none)", 0, 64, None),
        "likelihood": ("observation likelihood: gaussian (Eq. 6) or gibbs (Eq. 5)", None, None, LIKELIHOODS),
        "gibbs_mu": ("the Gibbs parameter mu of Eq. 5 (0: automatic, calibrated on labelled training views)", 0,
                     None, None),
        "n_noisy": ("noisy copies per model view for the Eq. 6 statistics", 0, 1000, None),
        "model_noise_sigma": ("noise of those copies (intensity in [0, 1])", 0, 1, None),
        "model_max_shift_px": ("largest shift of those copies, pixels", 0, 64, None),
        "image_noise_sigma": ("grey levels of noise added to every observed image", 0, 255, None),
        "motion_sigma_deg": ("motion noise sigma of the Eq. 15 motion model, degrees", 0, 90, None),
        "reward": ("reward of the learning (paper 5)", None, None, tuple(REWARDS)),
        "action_cost": ("cost subtracted per move", 0, None, None),
        "travel_cost_per_rad": ("lambda: reward units subtracted per radian of a move's joint travel (sum over the "
                                "arm joints and the turntable of |delta q|; core.travel; needs arm)", 0, None, None),
        "arm": ("arm configuration that executes the moves (core.arm_config: a name in config/arms or a file); the "
                "views environment reports travel; empty: none", None, None, None),
        "gamma": ("discount gamma of the returns (Eq. 19)", 0, 1, None),
        "q_prior_weight": ("weight of the pessimistic pseudo-pair of Q-hat (core.policy.KernelQPolicy); 0: the "
                           "paper's Eq. 22 without a prior pseudo-pair", 0, 1, None),
        "min_move_deg": ("the shortest move the learned policy considers, degrees (0: every move; core.policy."
                         "kernel_q, 'The price of motion')", 0, 180, None),
        "ekl_parzen_table_step_deg": ("faithful EKL (1-D): tabulate its Parzen densities at this step, degrees (0: "
                                      "the exact sums; a sixteenth of the window agrees within 1e-3; core.ekl."
                                      "faithful)", 0, 90, None),
        "action_width_deg": ("the width of the learned policy's kernel over the move, degrees (0: none, the paper's "
                             "Eq. 22; core.policy.kernel_q, 'A kernel over the move too')", 0, 360, None),
        "lookahead_simulations": ("the look-ahead policy's simulations per decision (core.policy."
                                  "lookahead; bench/bench_lookahead.py measures the decision time)",
                                  1, 100000, None),
        "lookahead_depth": ("the look-ahead policy's moves per simulation (core.policy.lookahead)",
                            1, 8, None),
        "parzen_bandwidth_deg": ("Parzen bandwidth of the EKL densities, degrees (0: automatic, the spacing of "
                                 "evenly spread particles)", 0, 90, None),
        "n_train_episodes": ("N_R, training episodes per class", 1, None, None),
        "train_returns": ("where a training episode ends, so where its returns (Eq. 19) stop: t_max (every view) or "
                          "terminal (the first view at the certainty threshold; core.training) or terminal_shortfall "
                          "(ends there, rewards counted as r - goal)", None, None,
                          TRAIN_RETURNS),
        "seed": ("seed of every random choice the scenario makes", 0, 2**31 - 1, None),
        "train_seed": ("seed of the experience base's training episodes (-1: seed; experiment "
                       "--train-seeds)", -1, None, None),
    }
    defaults = {f.name: f.default for f in fields(Scenario)}
    return {name: Param(name, defaults[name], text, lo, hi, choices)  # type: ignore[arg-type]
            for name, (text, lo, hi, choices) in rules.items()}


#: the scenario parameters with a plain range or set of choices (the others are checked in ``validate``)
SCENARIO_PARAMS: dict[str, Param] = _params()


def parse_set_items(items: Sequence[str], owner: str = "--set") -> dict[str, Any]:
    """``--set KEY=VALUE`` items (values read as YAML: numbers, lists, names) as scenario overrides; ValueError
    naming the item when one is not KEY=VALUE. The names are checked by :meth:`Scenario.replace`."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"{owner} expects KEY=VALUE, got {item!r}")
        out[key.strip()] = yaml.safe_load(value)
        if key.strip() in FILE_KEYS and isinstance(out[key.strip()], str) and out[key.strip()] \
                and (is_file_reference(out[key.strip()]) or key.strip() == "view_set"):
            out[key.strip()] = str(Path(out[key.strip()]).resolve())  # every process sees the same file
    return out
