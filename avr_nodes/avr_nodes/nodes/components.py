"""The core objects the nodes work with, in one bundle, built by the scenario pipeline.

Each node takes a :class:`Components` (the planner builds one and hands it to every node it hosts) or,
started on its own, loads it from its ``scenario`` parameter. This is the only place where the nodes
meet the core's construction API; the nodes themselves only call the objects' methods.
"""
from __future__ import annotations

import json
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
    episode_rngs: Callable[[int], dict[str, Any]]  # seed -> generators per role (and the int "env_seed")
    reward: Any = None  # core.rewards.Reward (belief, terminal, action) -> r, for train mode
    gamma: float = 0.5  # discount of the returns (Eq. 19), for train mode
    save_experience: Callable[[Any], Any] | None = None  # ExperienceBase -> the path recognize runs load it from
    experience_config: dict[str, Any] = field(default_factory=dict)
    view_radius: float = 1.0
    simulator_settings: dict[str, Any] = field(default_factory=dict)  # parameters of avr_sim's simulator node
    settings: dict[str, Any] = field(default_factory=dict)

    def simulator_ros_args(self) -> list[str]:
        """``--ros-args -p name:=value ...`` that start avr_sim's ``simulator`` for this scenario elsewhere."""
        out = ["--ros-args"]
        for k, v in self.simulator_settings.items():
            out += ["-p", f"{k}:={json.dumps(v) if isinstance(v, (list, str)) else v}"]
        return out

    def belief_from(self, data: Any) -> Belief:
        """A core Belief from avr_interfaces.conversions.BeliefData (validated)."""
        if tuple(data.class_names) != self.class_names:
            raise ValueError(f"belief classes {data.class_names} differ from the scenario's {self.class_names}")
        return Belief(data.class_names, data.classes, data.poses, data.weights, self.space).validate()


def episode_streams(seed: int) -> dict[str, Any]:
    """The random streams of one episode from its seed (the split of ``avr_nodes.experiment``'s core source:
    start, environment, filter, policy). The environment's is an int: it travels in the reset request."""
    s_start, s_env, s_filter, s_policy = np.random.SeedSequence(int(seed)).spawn(4)
    return {"start": np.random.default_rng(s_start), "env_seed": int(s_env.generate_state(1, np.uint32)[0]),
            "fusion": np.random.default_rng(s_filter), "policy": np.random.default_rng(s_policy)}


def episode_start(space: PoseSpace, n_classes: int, seed: int) -> tuple[int, np.ndarray]:
    """True class and start pose of the episode with ``seed``: class ``seed % n_classes`` (the planner gives
    episode i the seed ``seed + i``, so consecutive episodes cycle through the classes) and a start pose from
    the seed's start stream (core.training.random_start_pose)."""
    from avr_nodes.core.training import random_start_pose

    return int(seed) % int(n_classes), random_start_pose(space, episode_streams(seed)["start"])


_CACHE: dict[tuple[str, str | None, str | None], Components] = {}


def load(scenario: str, cache_dir: str | None = None, experience_file: str | None = None) -> Components:
    """Components for a scenario name or YAML path via the core pipeline (model and experience cached on disk)."""
    key = (scenario, cache_dir, experience_file)
    if key not in _CACHE:
        from avr_nodes.core.scenario import Pipeline, Scenario

        _CACHE[key] = from_pipeline(Pipeline(Scenario.load(scenario), cache_dir=cache_dir,
                                             experience_file=experience_file))
    return _CACHE[key]


def simulator_settings(s: Any) -> dict[str, Any]:
    """The simulator node's parameters that make it render the scenario ``s`` (a core.scenario.Scenario)."""
    return {"object_set": s.object_set, "dims": int(s.dims), "width": int(s.image_width),
            "height": int(s.image_height), "fov_deg": float(s.fov_deg), "radius": float(s.radius),
            "fixed_elevation_deg": float(s.fixed_elevation_deg), "elevation_min_deg": float(s.elevation_min_deg),
            "elevation_max_deg": float(s.elevation_max_deg), "background": s.background,
            "object_shift_px": float(s.object_shift_px), "image_noise_sigma": float(s.image_noise_sigma),
            "motion_sigma_deg": [float(s.motion_sigma_deg)], "seed": int(s.seed)}


def from_pipeline(pipe: Any) -> Components:
    """Components of a ``core.scenario.Pipeline``: builds (or loads) the model now; the experience base is
    trained (or loaded) when policy 'rl' is first asked for."""
    s = pipe.scenario
    obs = pipe.observation_model()
    space = s.space
    names = tuple(pipe.class_names)

    def save_experience(base: Any) -> Any:
        return pipe.store_experience(base)  # the next 'rl' policy loads the new file

    return Components(
        class_names=names, space=space, extractor=obs.extractor, likelihood=obs,
        make_filter=lambda rng: pipe.make_filter(rng),
        make_policy=lambda name: pipe.make_policy(name),
        termination=pipe.termination(),
        episode_start=lambda seed, episode: episode_start(space, len(names), seed),
        episode_rngs=episode_streams,
        reward=pipe.reward(), gamma=float(s.gamma), save_experience=save_experience,
        experience_config=dict(pipe.experience_config(), trained_by="planner train mode (node graph)"),
        view_radius=float(s.radius), simulator_settings=simulator_settings(s), settings={"scenario": s.name},
    )
