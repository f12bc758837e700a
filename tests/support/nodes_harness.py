"""Shared by the node tests: a small synthetic scenario and a stand-in simulator node.

Holds no tests itself. The synthetic renderer draws class- and azimuth-dependent stripes, so
a tiny PCA model is built in well under a second; the stand-in simulator executes the reset/move protocol
of avr_interfaces exactly as the real one must (image + ground-truth camera pose with the request's
stamp, Gaussian move noise seeded by the reset request).
"""
from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from rclpy.node import Node

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.core.episode import RenderEnvironment
from avr_nodes.core.experience import ExperienceBase
from avr_nodes.core.fusion import ParticleFilter
from avr_nodes.core.likelihood import GibbsLikelihood
from avr_nodes.core.model_build import build_model
from avr_nodes.core.policy import make_policy
from avr_nodes.core.rewards import make_reward
from avr_nodes.core.termination import Termination
from avr_nodes.core.types import PoseSpace
from avr_nodes.nodes import components
from avr_nodes.nodes.components import Components

CLASSES = ("stripes_a", "stripes_b", "stripes_c")
SPACE = PoseSpace(dims=1)
MOVE_NOISE_DEG = 1.0


def render(name: str, pose: np.ndarray) -> np.ndarray:
    k = CLASSES.index(name)
    az = np.radians(float(np.asarray(pose).reshape(-1)[0]))
    y, x = np.mgrid[0:16, 0:16] / 16.0
    img = 128 + 60 * np.sin(2 * np.pi * x * (k + 1) + az) + 40 * np.cos(2 * np.pi * y + 2 * az + k)
    return np.clip(img, 0, 255).astype(np.uint8)


_MODEL = None


def synthetic_components(n_particles: int = 300, t_max: int = 5, experience_path=None) -> Components:
    """The synthetic scenario; with ``experience_path`` train mode writes there and policy 'rl' loads from it."""
    global _MODEL
    if _MODEL is None:
        _MODEL = build_model(render, CLASSES, SPACE, np.arange(0.0, 360.0, 10.0), extractor="pca", n_components=6,
                             progress=False)
    model = _MODEL
    lik = GibbsLikelihood(model, mu=1.5)

    def policy(name: str):
        experience = None
        if name == "rl":
            if experience_path is None or not Path(experience_path).is_file():
                raise ValueError(f"policy 'rl' needs an experience base: none at {experience_path} (train first)")
            experience = ExperienceBase.load(experience_path)
        return make_policy(name, experience=experience, observation_model=lik)

    def save(base: ExperienceBase) -> Path:
        return base.save(experience_path)

    return Components(
        class_names=CLASSES, space=SPACE, extractor=model.extractor, likelihood=lik,
        make_filter=lambda rng: ParticleFilter(CLASSES, SPACE, n_particles, motion_sigma=2.0, rng=rng),
        make_policy=policy, reward=make_reward("class_certainty"), gamma=0.5,
        save_experience=None if experience_path is None else save,
        termination=Termination(0.9, t_max, len(CLASSES)),
        episode_start=lambda seed, episode: components.episode_start(SPACE, len(CLASSES), seed),
        episode_rngs=components.episode_streams,
    )


def make_environment(seed: int | None = 0) -> RenderEnvironment:
    return RenderEnvironment(render, CLASSES, SPACE, motion_sigma=MOVE_NOISE_DEG, rng=seed)


class EnvironmentSimulator(Node):
    """The simulator's side of the protocol over any core Environment (``env.rng`` is its noise stream).

    A reset request's seed reseeds ``env.rng``, as the real simulator's reset does.
    """

    def __init__(self, env, radius: float = 1.0, **kw):
        super().__init__("simulator", **kw)
        self.env = env
        self.radius = radius
        self.pub_image = topics.create_publisher(self, topics.IMAGE)
        self.pub_pose = topics.create_publisher(self, topics.CAMERA_POSE)
        self.pub_status = topics.create_publisher(self, topics.SIM_STATUS)
        self.subs = [topics.create_subscription(self, topics.SIM_RESET, self.on_reset),
                     topics.create_subscription(self, topics.MOVE, self.on_move)]

    def _answer(self, image, header):
        self.pub_pose.publish(cv.viewpoint_to_pose_msg(self.env.true_pose, header, radius=self.radius))
        self.pub_image.publish(cv.image_to_msg(image, header))

    def on_reset(self, msg):
        req = cv.ResetRequest.from_msg(msg)
        names = tuple(self.env.class_names)
        if req.object not in names:
            self.pub_status.publish(cv.Status("error", f"unknown object {req.object!r}: use one of {names}",
                                              req.header).to_msg())
            return
        self.env.rng = np.random.default_rng(req.seed)
        self._answer(self.env.reset(names.index(req.object), req.pose_deg), req.header)

    def on_move(self, msg):
        self._answer(self.env.move(cv.msg_to_move(msg, self.env.space.dims)), msg.header)


class FakeSimulator(EnvironmentSimulator):
    """EnvironmentSimulator on the synthetic renderer."""

    def __init__(self, **kw):
        super().__init__(make_environment(), **kw)


@contextmanager
def spinning(context, nodes) -> Iterator[object]:
    """A MultiThreadedExecutor spinning ``nodes`` in a background thread (yields it: ``add_node`` while it
    spins). The product's in-process graph runs on ``planner.bringup.GraphSpinner`` (EventsExecutor); the
    harness keeps rclpy's Python executor: with the EventsExecutor here, the in-process nodes of
    tests/reliability/test_reliability_processes.py missed the first image of a simulator in another process
    in 3 of ~5 fresh-clone runs (not understood yet; see the session note)."""
    from rclpy.executors import MultiThreadedExecutor

    ex = MultiThreadedExecutor(context=context)
    for n in nodes:
        ex.add_node(n)
    th = threading.Thread(target=ex.spin, daemon=True)
    th.start()
    try:
        yield ex
    finally:
        ex.shutdown()
        th.join(timeout=5)
        for n in nodes:
            n.destroy_node()


def quick_cups(cache_dir: Path):
    """The cups scenario's pipeline with model views every 3 degrees (not 1) and a short training (N_R = 2):
    a build of a few seconds, for graph tests on the real simulator."""
    from avr_nodes.assembly import Pipeline
    from avr_nodes.core.scenario import Scenario

    scenario = Scenario.load("cups").replace(model_azimuth_step_deg=3.0, n_train_episodes=2)
    return Pipeline(scenario, cache_dir=cache_dir, progress=False)


def quick_cups_file(cache_dir: Path, path: Path) -> Path:
    """:func:`quick_cups` with its model and experience base built into ``cache_dir`` (so a planner started on it
    runs episodes at once) and its scenario written to ``path``, the file a planner process takes."""
    pipe = quick_cups(cache_dir)
    try:
        pipe.model(), pipe.experience()
        return pipe.scenario.save(path)
    finally:
        pipe.close()
