"""Entropy-reward kernel-Q on a toy with sharp pose beliefs (the cups failure, issues 4 and 8).

The toy: two classes look the same from every azimuth except around 180 degrees, where a mark of
opposite sign appears; the pose is visible from everywhere and sharply (features cos, sin of the azimuth
with a small noise), so after one view the belief is a narrow peak of a few degrees per class, as on the
real cups. The only informative move brings the camera to 180: a = 180 - pose.

Measured on the cups (tools/quality/policy_diagnose.py): with the EKL's Parzen window at the particle
spacing (1 degree) the distance between the shifted query and a stored pair is ~0 only when their
post-move peaks coincide within a few degrees, and saturates otherwise, so a sparse base (random
training moves) leaves almost every move with no near pair: Q-hat there is the prior / the nearest far
pair, not a regression. A window of the order of the spacing of the stored post-move poses makes the
distance grow smoothly with the pose offset, and Q-hat follows the expected reward.
"""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.episode import RenderEnvironment
from avr_nodes.core.fusion import ParticleFilter
from avr_nodes.core.policy import KernelQConfig, KernelQPolicy
from avr_nodes.core.rewards import make_reward
from avr_nodes.core.termination import Termination
from avr_nodes.core.training import train_experience
from avr_nodes.core.types import Belief, PoseSpace
from support.synthetic_views import MarkToy, wrap180

NAMES = ("A", "B")
SPACE = PoseSpace(1)
SIGMA = 0.04  # pose noise ~ 2 degrees: sharp peaks
MARK_AT = 180.0
WORLD = MarkToy(sigma=SIGMA, mark_width=25.0, mark_at=MARK_AT)


def make_filter(seed=0):
    return ParticleFilter(NAMES, SPACE, 720, motion_sigma=1.0, rng=seed)


def first_view_belief(pose: float, seed: int = 0) -> Belief:
    return WORLD.first_view_belief(make_filter(seed), pose)


@pytest.fixture(scope="module")
def experience():
    env = RenderEnvironment(WORLD.render, NAMES, SPACE, motion_sigma=1.0, rng=1)
    return train_experience(env, WORLD, make_filter(2), make_reward("entropy"), Termination(0.9, 3),
                            n_episodes_per_class=12, gamma=0.0, rng=np.random.default_rng(3),
                            config={"task": "sharp toy"}, progress=False)


MOVES = np.arange(-175.0, 180.0 + 1e-9, 5.0)[:, None]
START_POSES = (0.0, 60.0, 120.0, 240.0, 300.0)


def informative(pose: float, move: np.ndarray) -> np.ndarray:
    return np.abs(wrap180(pose + np.asarray(move).reshape(-1) - MARK_AT)) <= 40.0


def test_the_belief_after_one_view_is_a_sharp_peak():
    b = first_view_belief(60.0)
    w = b.weights / b.weights.sum()
    sd = np.sqrt(np.dot(w, wrap180(b.poses[:, 0] - 60.0) ** 2))
    assert sd < 5.0
    assert b.class_probabilities() == pytest.approx([0.5, 0.5], abs=0.05)


def test_entropy_q_ranks_the_informative_move_first_with_a_wide_ekl_window(experience):
    policy = KernelQPolicy(experience, KernelQConfig(kernel_width=3.0, bandwidth=20.0, prior_weight=0.01))
    for pose in START_POSES:
        b = first_view_belief(pose)
        q = policy.q_hat(b, MOVES)
        good = informative(pose, MOVES)
        assert informative(pose, MOVES[int(np.argmax(q))]).all(), (pose, float(MOVES[int(np.argmax(q)), 0]))
        # the whole informative window scores above the uninformative moves on average (log 2 of class entropy)
        assert q[good].mean() > q[~good].mean() + 0.2, pose
        a = policy.select(b, np.random.default_rng(0))
        assert informative(pose, a).all(), (pose, a)


def test_a_window_at_the_particle_spacing_leaves_most_moves_without_a_near_pair(experience):
    """The diagnosed failure: at the 1-degree window the kernel reaches no stored pair for most moves."""
    narrow = KernelQPolicy(experience, KernelQConfig(kernel_width=3.0, bandwidth=1.0, prior_weight=0.01))
    wide = KernelQPolicy(experience, KernelQConfig(kernel_width=3.0, bandwidth=20.0, prior_weight=0.01))
    b = first_view_belief(60.0)
    reached = {}
    for name, pol in (("narrow", narrow), ("wide", wide)):
        dist = pol.explain(b, MOVES).distances
        reached[name] = float(np.mean(np.exp(-(dist.min(axis=1) / 3.0) ** 2) > 0.1))
    assert reached["narrow"] < 0.7
    assert reached["wide"] > 0.95
