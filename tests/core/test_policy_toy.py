"""Policies on a toy 1-D task where only one view is informative (issue 4 "must show").

The toy world: two classes look the same from every azimuth except around 180 degrees, where a
mark of opposite sign appears; the pose is visible from everywhere (features cos, sin of the
azimuth). After one view the pose is known and the class is not: the only informative move brings
the camera to azimuth 180, i.e. a = 180 - pose.
"""
from __future__ import annotations

import logging

import numpy as np
import pytest

from avr_nodes.core.episode import RenderEnvironment, run_episode
from avr_nodes.core.fusion import ParticleFilter
from avr_nodes.core.policy import (
    InformationGainPolicy,
    KernelQConfig,
    KernelQPolicy,
    Policy,
    RandomPolicy,
    make_policy,
)
from avr_nodes.core.rewards import make_reward
from avr_nodes.core.termination import Termination
from avr_nodes.core.training import train_experience
from avr_nodes.core.types import Belief, PoseSpace
from support.synthetic_views import MarkToy, wrap180

NAMES = ("A", "B")
SPACE = PoseSpace(1)
SIGMA = 0.25
MARK_AT = 180.0
WORLD = MarkToy(sigma=SIGMA, mark_width=15.0, mark_at=MARK_AT)  # renderer and observation model of the toy task


def make_filter(seed=0):
    return ParticleFilter(NAMES, SPACE, 360, motion_sigma=1.0, rng=seed)


def first_view_belief(pose: float, seed: int = 0) -> Belief:
    return WORLD.first_view_belief(make_filter(seed), pose)


@pytest.fixture(scope="module")
def experience():
    env = RenderEnvironment(WORLD.render, NAMES, SPACE, motion_sigma=1.0, rng=1)
    return train_experience(env, WORLD, make_filter(2), make_reward("class_certainty"), Termination(0.9, 3),
                            n_episodes_per_class=20, gamma=0.0, rng=np.random.default_rng(3),
                            config={"task": "toy"}, progress=False)


def test_training_stores_one_triple_per_move(experience):
    assert experience.size == 2 * 20 * 2  # classes x episodes x (T_max - 1) moves
    assert experience.q.min() >= 0.5 - 1e-9 and experience.q.max() <= 1.0 + 1e-9
    # moves that reached the mark were rewarded: the best stored Q comes from views near 180
    informative = experience.q > 0.9
    assert informative.any() and (~informative).any()


START_POSES = (0.0, 70.0, 250.0, 320.0)


@pytest.mark.parametrize("ekl", ["fast", "faithful"])
def test_trained_policy_picks_the_informative_move(experience, ekl):
    policy = KernelQPolicy(experience, KernelQConfig(kernel_width=2.0, ekl=ekl))
    for pose in START_POSES[: 4 if ekl == "fast" else 2]:
        a = policy.select(first_view_belief(pose), np.random.default_rng(0))
        assert abs(wrap180(pose + a[0] - MARK_AT)) <= 30.0, (ekl, pose, a)
    assert policy.n_fallbacks == 0


def test_information_gain_policy_picks_the_informative_move():
    policy = InformationGainPolicy(WORLD, n_azimuth=24, n_hypotheses=8, n_support=200)
    for pose in START_POSES:
        a = policy.select(first_view_belief(pose), np.random.default_rng(0))
        assert abs(wrap180(pose + a[0] - MARK_AT)) <= 15.0, (pose, a)


def test_q_hat_equals_stored_q_at_stored_pair_when_kernel_is_narrow(experience):
    for ekl in ("fast", "faithful"):
        policy = KernelQPolicy(experience, KernelQConfig(kernel_width=1e-3, ekl=ekl))
        for i in (0, 7, 33, 61):
            q = policy.q_hat(experience.belief(i), experience.actions[i][None, :], np.random.default_rng(i))
            assert q[0] == pytest.approx(experience.q[i], abs=1e-9), (ekl, i)


def test_same_seed_same_decisions(experience):
    b = first_view_belief(40.0)
    policies = [KernelQPolicy(experience, KernelQConfig(kernel_width=2.0, ekl="fast")),
                KernelQPolicy(experience, KernelQConfig(kernel_width=2.0, ekl="faithful")),
                InformationGainPolicy(WORLD), RandomPolicy()]
    for p in policies:
        assert isinstance(p, Policy)
        a1 = p.select(b, np.random.default_rng(11))
        a2 = p.select(b, np.random.default_rng(11))
        np.testing.assert_array_equal(a1, a2)
        assert -180.0 < a1[0] <= 180.0
    # a whole episode replays identically
    def episode(seed):
        env = RenderEnvironment(WORLD.render, NAMES, SPACE, 1.0, rng=seed)
        return run_episode(env, WORLD, make_filter(seed), policies[0], Termination(0.9, 4), 1, np.array([30.0]),
                           np.random.default_rng(seed))
    r1, r2 = episode(5), episode(5)
    assert [s.action is None or s.action.tolist() for s in r1.steps] == [
        s.action is None or s.action.tolist() for s in r2.steps]
    np.testing.assert_array_equal(r1.final.class_probabilities, r2.final.class_probabilities)


def test_planned_episodes_resolve_the_class_sooner_than_random(experience):
    planned = KernelQPolicy(experience, KernelQConfig(kernel_width=2.0, ekl="fast"))
    views = {"rl": [], "random": []}
    for name, pol in (("rl", planned), ("random", RandomPolicy())):
        for i, pose in enumerate(np.linspace(0, 330, 6)):
            env = RenderEnvironment(WORLD.render, NAMES, SPACE, 1.0, rng=i)
            res = run_episode(env, WORLD, make_filter(i), pol, Termination(0.9, 6), i % 2, np.array([pose]),
                              np.random.default_rng(i))
            views[name].append(res.n_views)
    assert np.mean(views["rl"]) < np.mean(views["random"])
    assert max(views["rl"]) <= 3


def test_fallback_when_no_stored_state_is_near(experience, caplog):
    policy = KernelQPolicy(experience, KernelQConfig(kernel_width=1e-6, ekl="fast"))
    # a belief unlike any stored one: all mass on class B spread uniformly
    far = Belief(NAMES, np.ones(360, dtype=int), np.arange(360.0)[:, None], np.full(360, 1 / 360), SPACE)
    with caplog.at_level(logging.INFO, logger="avr_nodes.core.policy"):
        a = policy.select(far, np.random.default_rng(0))
    assert policy.n_fallbacks == 1
    assert "falling back" in caplog.text
    np.testing.assert_array_equal(a, RandomPolicy().select(far, np.random.default_rng(0)))


def test_make_policy_names_and_errors(experience):
    assert make_policy("random").name == "random"
    assert make_policy("rl", experience=experience, kernel_width=5.0).name == "rl"
    assert make_policy("info_gain", observation_model=WORLD).name == "info_gain"
    with pytest.raises(ValueError, match="rl, random, info_gain"):
        make_policy("greedy")
    with pytest.raises(ValueError, match="experience base"):
        make_policy("rl")
    with pytest.raises(ValueError, match="kernel_width"):
        KernelQPolicy(experience, KernelQConfig(kernel_width=0.0))
    other = Belief(("X", "Y"), np.zeros(4, dtype=int), np.zeros((4, 1)), np.full(4, 0.25), SPACE)
    with pytest.raises(ValueError, match="does not match the experience base"):
        KernelQPolicy(experience, KernelQConfig(kernel_width=1.0)).select(other, np.random.default_rng(0))


def test_near_ties_resolve_to_the_first_candidate():
    from avr_nodes.core.policy import first_best

    assert first_best(np.array([0.3, 1.0, 1.0 + 1e-13, 0.9])) == 1
    assert first_best(np.array([0.3, 1.0 + 1e-13, 1.0, 0.9])) == 1
    assert first_best(np.array([2e-16, 6.7e-16, 0.69, 1e-17]), maximise=False) == 0
    assert first_best(np.array([-np.inf, 0.5, 0.6])) == 2
    assert first_best(np.array([0.5, 0.5 + 1e-6])) == 1


def _cluster(cls_share, centre, sd, m=360, seed=0):
    rng = np.random.default_rng(seed)
    cls = rng.choice(len(cls_share), size=m, p=cls_share)
    poses = np.mod(centre + sd * rng.normal(size=m), 360.0)[:, None]
    return Belief(NAMES, cls, poses, np.full(m, 1.0 / m), SPACE)


def test_prior_pseudo_pair_stops_extrapolation_to_unexplored_moves():
    from avr_nodes.core.experience import ExperienceBase

    ambiguous = _cluster([0.5, 0.5], 0.0, 8.0)
    certain_elsewhere = _cluster([0.0, 1.0], 200.0, 2.0, seed=1)
    base = ExperienceBase.from_triples([ambiguous, ambiguous, certain_elsewhere],
                                       np.array([[90.0], [-90.0], [0.0]]), np.array([0.6, 0.2, 1.0]))
    query = _cluster([0.5, 0.5], 0.0, 8.0, seed=2)
    paper = KernelQPolicy(base, KernelQConfig(kernel_width=2.0, bandwidth=2.0))
    guarded = KernelQPolicy(base, KernelQConfig(kernel_width=2.0, bandwidth=2.0, prior_weight=0.01))
    a_paper = paper.select(query, np.random.default_rng(0))[0]
    a_guarded = guarded.select(query, np.random.default_rng(0))[0]
    # Eq. 22 alone: a move near no stored pair takes the far pair's Q = 1 and wins
    assert abs(wrap180(a_paper - 90.0)) > 30.0 and abs(wrap180(a_paper + 90.0)) > 30.0
    assert paper.q_hat(query, np.array([[a_paper]]))[0] > 0.9
    # with the pessimistic pseudo-pair the known good move wins
    assert abs(wrap180(a_guarded - 90.0)) <= 5.0
    assert guarded.q_hat(query, np.array([[a_paper]]))[0] < 0.3
    with pytest.raises(ValueError, match="prior_weight"):
        KernelQPolicy(base, KernelQConfig(prior_weight=-1.0))
