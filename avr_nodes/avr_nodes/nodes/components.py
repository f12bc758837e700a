"""The core objects the nodes work with, in one bundle, built by the composition root (``avr_nodes.assembly``).

Each node takes a :class:`Components` (the planner builds one and hands it to every node it hosts) or,
started on its own, loads it from its ``scenario`` parameter. This is the only place where the nodes
meet the core's construction API; the nodes themselves only call the objects' methods.
"""
from __future__ import annotations

import json
import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from avr_nodes.core.experience import ExperienceBase
from avr_nodes.core.features import FeatureExtractor
from avr_nodes.core.fusion import ParticleFilter
from avr_nodes.core.likelihood import GaussianLikelihood, GibbsLikelihood
from avr_nodes.core.policy import Policy
from avr_nodes.core.rewards import Reward
from avr_nodes.core.seeds import episode_seeds
from avr_nodes.core.termination import Termination
from avr_nodes.core.types import Belief, PoseSpace
from avr_nodes.core.views import ViewLimits

if TYPE_CHECKING:
    from avr_nodes.assembly import Pipeline

log = logging.getLogger(__name__)


@dataclass
class Components:
    """What the graph needs from the core for one scenario."""

    class_names: tuple[str, ...]
    space: PoseSpace
    extractor: FeatureExtractor  # .observe(image) -> observed features
    likelihood: GaussianLikelihood | GibbsLikelihood  # .log_likelihood(features, classes, poses) -> (M,)
    make_filter: Callable[[np.random.Generator], ParticleFilter]  # (reset, step, belief)
    make_policy: Callable[[str], Policy]  # policy name -> Policy (.select(belief, rng))
    termination: Termination  # .check(belief, t) -> TerminationDecision
    episode_start: Callable[[int, int], tuple[int, np.ndarray]]  # (seed, episode) -> (true class, start pose)
    episode_rngs: Callable[[int], dict[str, Any]]  # seed -> generators per role (and the int "env_seed")
    reward: Reward | None = None  # (belief, terminal, action) -> r, for train mode
    gamma: float = 0.5  # discount of the returns (Eq. 19), for train mode
    # (base[, overwrite=True]) -> the path written (assembly.Pipeline.store_experience: a new file unless overwrite)
    save_experience: Callable[..., Path] | None = None
    experience_config: dict[str, Any] = field(default_factory=dict)
    view_radius: float = 1.0
    simulator_settings: dict[str, Any] = field(default_factory=dict)  # parameters of the simulator node
    settings: dict[str, Any] = field(default_factory=dict)  # "scenario": name; per node role: its scenario settings
    # the scenario's reachable views (core.views): the viewpoint_policy node then waits for each capture's
    # avr/allowed_moves; None: every view
    view_limits: ViewLimits | None = None
    # the scenario's parameters (core.scenario.Scenario.to_params): what a scenario key given to a
    # node as a parameter is compared with (nodes.overrides); empty when put together by hand
    scenario_params: dict[str, Any] = field(default_factory=dict)

    def simulator_ros_args(self) -> list[str]:
        """``--ros-args -p name:=value ...`` that start the simulation package's ``simulator`` for this scenario
        elsewhere."""
        out = ["--ros-args"]
        for k, v in self.simulator_settings.items():
            out += ["-p", f"{k}:={json.dumps(v) if isinstance(v, (list, str)) else v}"]
        return out

    @property
    def scenario(self) -> str:
        """The scenario's name ('' when the components were put together by hand, e.g. in a test)."""
        return str(self.settings.get("scenario", ""))

    def node_settings(self, role: str) -> dict[str, Any]:
        """The settings the node of ``role`` (``consistency.ROLES``) runs with, as JSON: what can be read off the
        objects it uses (the classes, the pose space, the model's checksum, the likelihood's parameters, the
        termination's threshold and T_max, the experience base's configuration) and what the composition root
        put into ``settings[role]`` (the filter's particles and motion noise, the policy's settings). Its hash is
        the node's fingerprint (``consistency.fingerprint``): equal settings, equal computation."""
        if role not in NODE_ROLES:
            raise ValueError(f"unknown node role {role!r}: use one of {', '.join(NODE_ROLES)}")
        out: dict[str, Any] = {"classes": list(self.class_names),
                               "pose_space": {"dims": int(self.space.dims),
                                              "elevation_range": [float(v) for v in self.space.elevation_range]}}
        if role != "termination":
            out["model_checksum"] = str(getattr(getattr(self.likelihood, "model", None), "checksum", ""))
            out["extractor"] = type(self.extractor).__name__
        if role == "belief_fusion":
            lik = self.likelihood
            out["likelihood"] = {"type": type(lik).__name__, **{k: getattr(lik, k) for k in
                                                                ("mu", "temperature", "variance_floor")
                                                                if hasattr(lik, k)}}
        elif role == "viewpoint_policy":
            out["experience"] = self.experience_config
        elif role == "termination":
            out.update(certainty_threshold=getattr(self.termination, "threshold", None),
                       t_max=getattr(self.termination, "t_max", None), view_radius=self.view_radius)
        out.update(self.settings.get(role, {}))
        return _json(out)

    def belief_from(self, data: Any) -> Belief:
        """A core Belief from avr_interfaces.conversions.BeliefData (validated)."""
        if tuple(data.class_names) != self.class_names:
            raise ValueError(f"belief classes {data.class_names} differ from the scenario's {self.class_names}")
        return Belief(data.class_names, data.classes, data.poses, data.weights, self.space).validate()


def _json(value: Any) -> Any:
    """``value`` as plain JSON (numpy numbers and tuples become numbers and lists; anything else its text)."""
    return json.loads(json.dumps(value, sort_keys=True, default=str))


def episode_streams(seed: int) -> dict[str, Any]:
    """The random streams of one episode from its seed (``core.seeds.episode_seeds``, the split of
    ``avr_nodes.experiments.sources``' core source too). The environment's is an int: it travels in the reset request."""
    seeds = episode_seeds(seed)
    return {"start": np.random.default_rng(seeds.start), "env_seed": seeds.environment_seed(),
            "fusion": np.random.default_rng(seeds.filter), "policy": np.random.default_rng(seeds.policy)}


def episode_start(space: PoseSpace, n_classes: int, seed: int,
                  limits: ViewLimits | None = None) -> tuple[int, np.ndarray]:
    """True class and start pose of the episode with ``seed``: class ``seed % n_classes`` (the planner gives
    episode i the seed ``seed + i``, so consecutive episodes cycle through the classes) and a start pose from
    the seed's start stream (core.training.random_start_pose; in the allowed elevation band of ``limits``)."""
    from avr_nodes.core.training import random_start_pose

    return int(seed) % int(n_classes), random_start_pose(space, episode_streams(seed)["start"], limits)


#: the recognition nodes' roles (their default node names)
NODE_ROLES = ("feature_extractor", "belief_fusion", "viewpoint_policy", "termination")
#: the scenario settings of the particle filter (``avr_nodes.assembly.Pipeline.make_filter``): part of the
#: belief_fusion node's settings
FUSION_SETTINGS = ("n_particles", "motion_sigma_deg")
#: the scenario settings the kernel-Q policy is built with (``avr_nodes.assembly.Pipeline.make_policy``) beyond the
#: experience base's configuration: part of the viewpoint_policy node's settings
#: (``train_returns`` needs no entry: it is in the experience base's configuration, ``experience`` above)
POLICY_SETTINGS = ("kernel_width_d", "ekl", "parzen_bandwidth_deg", "ekl_azimuth_step_deg", "ekl_elevation_step_deg",
                   "q_prior_weight", "ekl_distance_scale", "min_move_deg",
                   "action_width_deg", "ekl_parzen_table_step_deg")

_CACHE: dict[tuple[str, str | None, str | None, str], Components] = {}


def load(scenario: str, cache_dir: str | None = None, experience_file: str | None = None,
         overrides: Mapping[str, Any] | None = None) -> Components:
    """Components for a scenario name or YAML path via the composition root (model and experience
    cached on disk), with ``overrides`` (scenario keys, as ``experiment --set`` gives them) applied.
    A parameter the object set's classes refuse is named with the scenario file."""
    given = json.dumps(dict(overrides or {}), sort_keys=True, default=str)
    key = (scenario, cache_dir, experience_file, given)
    if key not in _CACHE:
        from avr_nodes.assembly import Pipeline
        from avr_nodes.core.scenario import Scenario, scenario_file

        loaded = Scenario.load(scenario)
        try:
            if overrides:
                loaded = loaded.replace(**overrides)
            pipe = Pipeline(loaded, cache_dir=cache_dir, experience_file=experience_file)
        except ValueError as exc:  # the class-dependent checks (Scenario.check_classes) or an unknown object set
            raise ValueError(f"{scenario_file(scenario)}: {exc}") from exc
        _CACHE[key] = from_pipeline(pipe)
    return _CACHE[key]


def from_pipeline(pipe: Pipeline) -> Components:
    """Components of an ``avr_nodes.assembly.Pipeline``: builds (or loads) the model now; the experience base
    is trained (or loaded) when policy 'rl' is first asked for."""
    from avr_nodes.assembly import simulator_settings

    s = pipe.scenario
    obs = pipe.observation_model()
    space = s.space
    names = tuple(pipe.class_names)
    limits = s.view_limits()
    # the limits are part of the policy node's settings only when set (the fingerprints of unlimited scenarios stay)
    view_settings = {} if limits is None else {"view_limits": limits.to_dict()}

    def save_experience(base: ExperienceBase, overwrite: bool = False) -> Path:
        return pipe.store_experience(base, overwrite=overwrite)  # a new file unless overwrite

    return Components(
        class_names=names, space=space, extractor=obs.extractor, likelihood=obs,
        make_filter=lambda rng: pipe.make_filter(rng),
        make_policy=lambda name: pipe.make_policy(name),
        termination=pipe.termination(),
        episode_start=lambda seed, episode: episode_start(space, len(names), seed, limits),
        episode_rngs=episode_streams,
        reward=pipe.reward(), gamma=float(s.gamma), save_experience=save_experience,
        experience_config=dict(pipe.experience_config(), trained_by="planner train mode (node graph)"),
        view_radius=float(s.radius), simulator_settings=simulator_settings(s),
        settings={"scenario": s.name, "belief_fusion": {k: getattr(s, k) for k in FUSION_SETTINGS},
                  "viewpoint_policy": {**{k: getattr(s, k) for k in POLICY_SETTINGS}, **view_settings}},
        view_limits=limits, scenario_params=_json(s.to_params()),
    )
