"""Policies plan within the reachable views: every policy proposes only moves of the allowed set, an environment with
view limits keeps every executed view in them (for every policy, and for training), and without limits nothing
changes (the same decisions and random streams)."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.episode import EpisodeRun, RenderEnvironment, run_episode
from avr_nodes.core.experience import ExperienceBase
from avr_nodes.core.fusion import ParticleFilter
from avr_nodes.core.likelihood import GaussianLikelihood
from avr_nodes.core.model_build import build_model
from avr_nodes.core.policy import (
    InformationGainCostPolicy,
    InformationGainPolicy,
    KernelQConfig,
    KernelQPolicy,
    RandomPolicy,
)
from avr_nodes.core.rewards import make_reward
from avr_nodes.core.termination import Termination
from avr_nodes.core.training import random_start_pose, train_experience
from avr_nodes.core.types import Belief, PoseSpace
from avr_nodes.core.views import MoveSet, ViewLimits
from support.synthetic_views import MarkToy, SyntheticRenderer

NAMES = ("A", "B")
S1 = PoseSpace(1)
S2 = PoseSpace(2, (10.0, 80.0))
WORLD = MarkToy(sigma=0.25, mark_width=15.0, mark_at=180.0)
SECTOR = ViewLimits(((30.0, 120.0),))  # a 90-degree sector
SETS_1D = (MoveSet(((-45.0, 45.0),)), MoveSet(((-180.0, -150.0), (120.0, 180.0))), MoveSet(((10.0, 10.4),)),
           MoveSet(((-90.0, -60.0), (20.0, 25.0))))


def abs_move_travel(pose, moves):
    return np.radians(np.abs(np.asarray(moves)[:, 0]))


def make_filter(seed=0, space=S1, names=NAMES, m=360):
    return ParticleFilter(names, space, m, motion_sigma=1.0, rng=seed)


def first_view_belief(pose: float, seed: int = 0) -> Belief:
    return WORLD.first_view_belief(make_filter(seed), pose)


@pytest.fixture(scope="module")
def experience():
    env = RenderEnvironment(WORLD.render, NAMES, S1, motion_sigma=1.0, rng=1)
    return train_experience(env, WORLD, make_filter(2), make_reward("class_certainty"), Termination(0.9, 3),
                            n_episodes_per_class=10, gamma=0.0, rng=np.random.default_rng(3), progress=False)


def policies_1d(experience):
    return {"random": RandomPolicy(), "info_gain": InformationGainPolicy(WORLD, n_hypotheses=6, n_support=120),
            "info_gain_cost": InformationGainCostPolicy(WORLD, abs_move_travel, 0.05, n_hypotheses=6, n_support=120),
            "rl_fast": KernelQPolicy(experience, KernelQConfig(kernel_width=2.0, ekl="fast")),
            "rl_faithful": KernelQPolicy(experience, KernelQConfig(kernel_width=2.0, ekl="faithful", n_mc=16)),
            "rl_nelder_mead": KernelQPolicy(experience, KernelQConfig(kernel_width=2.0, refine="nelder-mead"))}


def test_without_a_set_the_decisions_and_streams_are_todays(experience):
    b = first_view_belief(70.0)
    for name, pol in policies_1d(experience).items():
        r1, r2 = np.random.default_rng(5), np.random.default_rng(5)
        np.testing.assert_array_equal(pol.select(b, r1), pol.select(b, r2, allowed=None), err_msg=name)
        assert r1.random() == r2.random(), name  # the same draws


def test_every_policy_proposes_only_allowed_moves_1d(experience):
    pols = policies_1d(experience)
    for pose in (0.0, 100.0, 250.0):
        b = first_view_belief(pose)
        for moves in SETS_1D:
            for name, pol in pols.items():
                a = pol.select(b, np.random.default_rng(1), allowed=moves)
                assert a.shape == (1,) and bool(moves.contains(a)[0]), (name, pose, moves, a)


def test_a_set_of_the_wrong_dims_is_refused(experience):
    with pytest.raises(ValueError, match="2-D but the belief's pose space is 1-D"):
        RandomPolicy().select(first_view_belief(0.0), np.random.default_rng(0), allowed=MoveSet(((0.0, 1.0),),
                                                                                                  (0.0, 1.0)))


def test_a_set_narrower_than_a_grid_cell_still_gets_a_learned_move(experience):
    pol = KernelQPolicy(experience, KernelQConfig(kernel_width=2.0, ekl="fast"))
    a = pol.select(first_view_belief(30.0), np.random.default_rng(0), allowed=MoveSet(((10.1, 10.4),)))
    assert 10.1 - 1e-9 <= float(a[0]) <= 10.4 + 1e-9 and pol.n_fallbacks == 0


def test_info_gain_spreads_its_candidates_over_the_set():
    pol = InformationGainPolicy(WORLD, n_azimuth=4)
    cands = pol.candidates(first_view_belief(0.0), MoveSet(((-45.0, 45.0),)))
    np.testing.assert_allclose(cands[:, 0], [-45.0, -15.0, 15.0, 45.0])
    full = pol.candidates(first_view_belief(0.0), MoveSet(((-180.0, 180.0),)))
    np.testing.assert_array_equal(full, pol.candidates(first_view_belief(0.0)))  # every azimuth: today's grid


# ------------------------------------------------------------------------------------------------ 2-D

@pytest.fixture(scope="module")
def world_2d():
    names = ("cup", "duck", "mug")
    render = SyntheticRenderer(names)
    model = build_model(render, names, S2, np.arange(0.0, 360.0, 15.0), np.arange(10.0, 81.0, 10.0), n_components=6,
                        n_noisy=8, covariance="diag", noise_sigma=0.02, max_shift=0, rng=0, progress=False)
    return names, render, GaussianLikelihood(model)


def test_every_policy_proposes_only_allowed_moves_2d(world_2d):
    names, render, lik = world_2d
    pf = ParticleFilter(names, S2, 900, motion_sigma=1.0, rng=3)
    f = lik.observe(render(names[1], np.array([40.0, 30.0])))
    pf.step(None, lambda c, q: lik.log_likelihood(f, c, q))
    belief = pf.belief
    rng = np.random.default_rng(0)
    bases = [belief] * 6
    base = ExperienceBase.from_triples(bases, np.column_stack([rng.uniform(-180, 180, 6), rng.uniform(-20, 20, 6)]),
                                       rng.uniform(0, 1, 6))
    pols = {"random": RandomPolicy(), "info_gain": InformationGainPolicy(lik, n_hypotheses=4, n_support=64),
            "rl_fast": KernelQPolicy(base, KernelQConfig(kernel_width=50.0, ekl="fast")),
            "rl_faithful": KernelQPolicy(base, KernelQConfig(kernel_width=50.0, ekl="faithful", n_mc=8,
                                                             search_candidates=6))}
    sets = (ViewLimits(((0.0, 90.0),), (20.0, 50.0)).moves_from(np.array([45.0, 30.0]), S2),
            ViewLimits(((300.0, 330.0),)).moves_from(np.array([80.0, 70.0]), S2))
    for moves in sets:
        for name, pol in pols.items():
            a = pol.select(belief, np.random.default_rng(2), allowed=moves)
            assert a.shape == (2,) and bool(moves.contains(a)[0]), (name, moves, a)


# ---------------------------------------------------------------------------------------------- episodes

def limited_env(seed: int, limits: ViewLimits = SECTOR, space: PoseSpace = S1) -> RenderEnvironment:
    return RenderEnvironment(WORLD.render, NAMES, space, motion_sigma=2.0, rng=seed, limits=limits)


def cell_views(env: RenderEnvironment, result) -> np.ndarray:
    assert env.views is not None
    return np.array([env.views.cell_view(s.true_pose) for s in result.steps])


def test_every_executed_view_stays_in_a_90_degree_sector_for_every_policy(experience):
    trained = train_experience(limited_env(7), WORLD, make_filter(2), make_reward("class_certainty"),
                               Termination(0.9, 4), n_episodes_per_class=6, gamma=0.0, rng=np.random.default_rng(3),
                               progress=False)
    pols = {**policies_1d(experience), "rl_sector": KernelQPolicy(trained, KernelQConfig(kernel_width=2.0))}
    for name, pol in pols.items():
        for ep in range(3):
            env = limited_env(10 + ep)
            start = random_start_pose(S1, np.random.default_rng(ep))
            res = run_episode(env, WORLD, make_filter(ep), pol, Termination(0.9, 5), ep % 2, start,
                              np.random.default_rng(ep), run_to_t_max=True)
            views = cell_views(env, res)
            assert SECTOR.contains(views).all(), (name, ep, views.ravel())
            np.testing.assert_allclose(res.steps[0].true_pose, start)  # the relative start pose is the one given
            assert len(res.steps) == 5


def test_training_draws_its_moves_from_the_set():
    env = limited_env(4)
    seen: list[bool] = []

    class Checked(RandomPolicy):
        def select(self, belief, rng, allowed=None):
            a = super().select(belief, rng, allowed)
            seen.append(allowed is not None and bool(allowed.contains(a)[0]))
            return a

    for ep in range(4):
        run_episode(env, WORLD, make_filter(ep), Checked(), Termination(0.9, 4), ep % 2,
                    random_start_pose(S1, np.random.default_rng(ep)), np.random.default_rng(ep), run_to_t_max=True)
    assert len(seen) == 12 and all(seen)
    base = train_experience(limited_env(5), WORLD, make_filter(2), make_reward("class_certainty"), Termination(0.9, 4),
                            n_episodes_per_class=3, gamma=0.0, rng=0, progress=False)
    assert np.all(np.abs(base.actions) <= 90.0 + 1e-9)  # a move within a 90-degree sector is at most 90 degrees


def test_a_move_outside_the_set_goes_to_the_nearest_allowed_view():
    env = limited_env(2)
    env.motion_sigma = np.zeros(1)
    run = EpisodeRun(env, WORLD, make_filter(0), Termination(0.99, 6), 0, np.array([10.0]))
    for move in (170.0, -170.0, 90.0):
        run.advance(np.array([move]))
        cell = env.views.cell_view(env.true_pose)
        assert SECTOR.contains(cell).all()
        assert min(abs(cell[0] - 30.0), abs(cell[0] - 120.0)) < 1e-6  # projected to an end of the sector
        allowed = run.allowed_moves()
        assert allowed is not None and allowed.contains(np.zeros(1)).all()


def test_2d_limits_keep_the_elevation_in_the_band():
    lim = ViewLimits(((0.0, 90.0),), (30.0, 50.0))
    names = ("a", "b")
    render = SyntheticRenderer(names)

    def features(image):
        return np.asarray(image, dtype=np.float64).ravel()[:4]

    env = RenderEnvironment(render, names, S2, motion_sigma=3.0, rng=1, limits=lim)
    env.reset(0, np.array([200.0, 75.0]))
    assert env.true_pose[1] == 50.0 and lim.contains(env.cell_view).all()
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = RandomPolicy().select(Belief(names, [0], [[0.0, 40.0]], [1.0], S2), rng, allowed=env.allowed_moves())
        env.move(a)
        assert lim.contains(env.cell_view).all()
    assert features(env._image()).shape == (4,)


def test_without_limits_the_environment_draws_as_before():
    def episode(limits):
        env = RenderEnvironment(WORLD.render, NAMES, S1, motion_sigma=1.0, rng=3, limits=limits)
        res = run_episode(env, WORLD, make_filter(1), RandomPolicy(), Termination(0.9, 5), 1, np.array([40.0]),
                          np.random.default_rng(2), run_to_t_max=True)
        assert env.allowed_moves() is None
        return [s.true_pose.tolist() for s in res.steps] + [s.action.tolist() for s in res.steps[1:]]

    assert episode(None) == episode(ViewLimits()) == episode(ViewLimits(((0.0, 360.0),)))
