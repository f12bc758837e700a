"""Where a training episode ends (scenario ``train_returns``, core.training): at T_max or at the terminal state.

The paper's termination component ends an episode at the class certainty "in both reinforcement learning training
and evaluation" (paper 2.1); with ``train_returns: terminal`` the moves after the first terminal view are not stored
and their rewards enter no return (Eq. 19).
"""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.episode import RenderEnvironment
from avr_nodes.core.experience import ExperienceBase, config_differences
from avr_nodes.core.fusion import ParticleFilter
from avr_nodes.core.rewards import make_reward
from avr_nodes.core.scenario import Scenario
from avr_nodes.core.termination import Termination
from avr_nodes.core.training import TRAIN_RETURNS, experience_from_sequences, first_terminal_view, train_experience
from avr_nodes.core.types import Belief, PoseSpace

NAMES = ("p", "q")


def _belief(i: int) -> Belief:
    return Belief(NAMES, np.array([0, 1]), np.array([[float(i)], [180.0]]), np.array([0.5, 0.5]), PoseSpace(1))


def _toy_episode() -> tuple[int, list[Belief], list[np.ndarray], list[float]]:
    """Five views, four moves; rewards r_1..r_4 (Eq. 19's r_{t+1} of move t)."""
    return 0, [_belief(i) for i in range(4)], [np.array([10.0 * (i + 1)]) for i in range(4)], [-3.0, -2.0, -1.0, -0.5]


# view 3 (index 2) is the first terminal one: the episode keeps moves 0 and 1 (rewards r_1, r_2)
FLAGS = [False, False, True, False, True]


def test_terminal_returns_stop_at_the_first_terminal_view():
    ep = _toy_episode()
    full = experience_from_sequences([ep], gamma=1.0)
    cut = experience_from_sequences([ep], gamma=1.0, config={"train_returns": "terminal"}, terminal=[FLAGS])
    np.testing.assert_allclose(full.q, [-6.5, -3.5, -1.5, -0.5])  # every remaining reward up to T_max
    np.testing.assert_allclose(cut.q, [-5.0, -2.0])  # only the rewards up to the terminal view
    np.testing.assert_array_equal(cut.step, [0, 1])
    np.testing.assert_array_equal(cut.actions, full.actions[:2])
    half = experience_from_sequences([ep], gamma=0.5, config={"train_returns": "terminal"}, terminal=[FLAGS])
    np.testing.assert_allclose(half.q, [-3.0 + 0.5 * -2.0, -2.0])
    assert cut.config == {"train_returns": "terminal"}


def test_terminal_rule_edge_cases_and_errors():
    ep = _toy_episode()
    never = experience_from_sequences([ep], 1.0, {"train_returns": "terminal"}, [[False] * 5])
    np.testing.assert_allclose(never.q, experience_from_sequences([ep], 1.0).q)  # no terminal view: as t_max
    assert first_terminal_view([True, False]) == 0 and first_terminal_view([False]) is None
    # an episode certain at its first view stores no pair (the paper's episode ends before any move)
    other = (1, *_toy_episode()[1:])
    only = experience_from_sequences([ep, other], 1.0, {"train_returns": "terminal"}, [[True] * 5, FLAGS])
    np.testing.assert_array_equal(only.episode, [1, 1])
    with pytest.raises(ValueError, match="terminal flags"):
        experience_from_sequences([ep], 1.0, {"train_returns": "terminal"})
    with pytest.raises(ValueError, match="one per view"):
        experience_from_sequences([ep], 1.0, {"train_returns": "terminal"}, [FLAGS[:4]])
    with pytest.raises(ValueError, match="train_returns must be one of t_max, terminal"):
        experience_from_sequences([ep], 1.0, {"train_returns": "end"})


class _Model:
    """Features (cos az, sin az, a weak class mark): the class certainty grows over a few views."""

    def _mean(self, classes: np.ndarray, poses: np.ndarray) -> np.ndarray:
        az = np.deg2rad(np.asarray(poses, dtype=np.float64).reshape(len(np.atleast_1d(classes)), -1)[:, 0])
        mark = np.where(np.asarray(classes).reshape(-1) == 0, 0.15, -0.15)
        return np.column_stack([np.cos(az), np.sin(az), mark])

    def render(self, name: str, pose: np.ndarray) -> np.ndarray:
        return self._mean(np.array([NAMES.index(name)]), np.asarray(pose).reshape(1, -1))[0]

    def observe(self, image: np.ndarray) -> np.ndarray:
        return np.asarray(image, dtype=np.float64)

    def log_likelihood(self, features: np.ndarray, classes: np.ndarray, poses: np.ndarray) -> np.ndarray:
        d = self._mean(classes, poses) - features[None, :]
        return -0.5 * np.sum(d * d, axis=1) / 0.2**2


def _train(returns: str) -> ExperienceBase:
    model, space = _Model(), PoseSpace(1)
    env = RenderEnvironment(model.render, NAMES, space, motion_sigma=1.0, rng=1)
    pf = ParticleFilter(NAMES, space, 180, motion_sigma=1.0, rng=2)
    return train_experience(env, model, pf, make_reward("entropy"), Termination(0.9, 6), 3, 1.0,
                            np.random.default_rng(3), progress=False, returns=returns)


def test_train_experience_terminal_is_the_t_max_run_cut_at_the_certainty():
    full, cut = _train("t_max"), _train("terminal")
    assert full.size == 2 * 3 * 5 and 0 < cut.size < full.size
    assert cut.config == {"train_returns": "terminal"}
    for ep in range(6):
        f, c = full.episode == ep, cut.episode == ep
        n = int(c.sum())
        np.testing.assert_array_equal(cut.actions[c], full.actions[f][:n])  # the same random draws
        np.testing.assert_array_equal(cut.weights[c], full.weights[f][:n])
        if n < 5:  # ended at a terminal view: the return lacks the rewards after it (all < 0: entropy)
            assert np.all(cut.q[c] > full.q[f][:n])
            # R_t(t_max) - R_t(terminal) is the same for every kept step: the rewards after the terminal view
            gap = full.q[f][:n] - cut.q[c]
            np.testing.assert_allclose(gap, gap[0])
            np.testing.assert_allclose(gap[0], full.q[f][n] if n < 5 else 0.0)
        else:
            np.testing.assert_allclose(cut.q[c], full.q[f])


def test_scenario_key_and_config_comparison():
    s = Scenario.load("cups")
    # the shipped scenario ends training episodes at the class certainty; t_max (the rule before) stays a key
    assert s.train_returns == "terminal_shortfall" and TRAIN_RETURNS[0] == "t_max"
    assert s.replace(train_returns="t_max").train_returns == "t_max"
    assert s.replace(train_returns="terminal").train_returns == "terminal"
    with pytest.raises(ValueError, match="train_returns"):
        s.replace(train_returns="certainty")
    # a base recorded without the key is a t_max base: it matches a t_max configuration, not a terminal one
    assert config_differences({"gamma": 1.0}, {"gamma": 1.0}) == []
    assert config_differences({"gamma": 1.0}, {"gamma": 1.0, "train_returns": "terminal"}) == [
        "train_returns: file has 't_max', expected 'terminal'"]
    assert config_differences({"gamma": 1.0, "train_returns": "terminal"}, {"gamma": 1.0}) == [
        "train_returns: file has 'terminal', expected 't_max'"]


def test_experience_config_records_the_rule_only_off_default(tmp_path):
    from avr_nodes.assembly import Pipeline

    class _Stub:
        checksum = "c"

    pipes = [Pipeline(Scenario.load("cups").replace(train_returns=r), cache_dir=tmp_path) for r in TRAIN_RETURNS]
    for p in pipes:
        p.model = lambda: _Stub()  # type: ignore[method-assign]
    plain, terminal, shortfall = (p.experience_config() for p in pipes)
    assert "train_returns" not in plain  # unchanged key: the cached t_max bases stay valid
    assert terminal == {**plain, "train_returns": "terminal"}
    assert shortfall == {**plain, "train_returns": "terminal_shortfall"}
    assert len({p.default_experience_path() for p in pipes}) == 3
    plain, terminal = ({**c, "n_particles": 2} for c in (plain, terminal))  # the toy belief's two particles
    base = ExperienceBase.from_triples([_belief(0)], np.array([[1.0]]), np.array([-1.0]), config=plain)
    path = base.save(tmp_path / "b.npz")
    ExperienceBase.load(path, expected_config=plain)
    with pytest.raises(ValueError, match="train_returns: file has 't_max', expected 'terminal'"):
        ExperienceBase.load(path, expected_config=terminal)
    with pytest.raises(ValueError, match="train_returns: base has 't_max', scenario 'terminal'"):
        pipes[1].store_experience(base)


def test_the_planner_compares_the_distance_scale():
    from avr_nodes.nodes.components import POLICY_SETTINGS

    s = Scenario.load("cups")
    settings = [{k: getattr(x, k) for k in POLICY_SETTINGS} for x in (s, s.replace(ekl_distance_scale=1))]
    assert settings[0]["ekl_distance_scale"] == 10.0 and settings[0] != settings[1]  # what from_pipeline sends


def test_terminal_returns_give_the_remaining_steps_the_goal_reward():
    """A positive reward (class certainty) would make an early end look worse than a late one: with goal_reward
    (core.rewards.Reward.goal) each step after the terminal view up to T_max earns it."""
    from avr_nodes.core.rewards import GOAL_REWARDS, make_reward

    ep = (0, [_belief(i) for i in range(4)], [np.array([10.0 * (i + 1)]) for i in range(4)], [0.5, 0.9, 0.95, 0.97])
    cut = experience_from_sequences([ep], 1.0, {"train_returns": "terminal"}, [FLAGS], goal_reward=1.0)
    np.testing.assert_allclose(cut.q, [0.5 + 0.9 + 1.0 + 1.0, 0.9 + 1.0 + 1.0])  # moves 0, 1 stored; 2 steps at 1
    np.testing.assert_array_equal(cut.step, [0, 1])
    half = experience_from_sequences([ep], 0.5, {"train_returns": "terminal"}, [FLAGS], goal_reward=1.0)
    np.testing.assert_allclose(half.q, [0.5 + 0.5 * 0.9 + 0.25 + 0.125, 0.9 + 0.5 + 0.25])
    # the default (0) is the rule as it was
    np.testing.assert_allclose(experience_from_sequences([ep], 1.0, {"train_returns": "terminal"}, [FLAGS]).q,
                               [1.4, 0.9])
    assert make_reward("class_certainty").goal == 1.0 and make_reward("entropy").goal == 0.0
    assert set(GOAL_REWARDS) == set(__import__("avr_nodes.core.rewards", fromlist=["REWARDS"]).REWARDS)
    # the scenario's base key names it only when it is not 0: the entropy (cups) bases keep their keys
    cups, figures = Scenario.load("cups"), Scenario.load("figures")
    assert "terminal_goal_reward" not in cups.replace(train_returns="terminal").experience_config("c")
    assert figures.replace(train_returns="terminal").experience_config("c")["terminal_goal_reward"] == 1.0
    assert "terminal_goal_reward" not in figures.replace(train_returns="t_max").experience_config("c")
    assert figures.experience_config("c")["terminal_goal_reward"] == 1.0  # shipped: terminal_shortfall


def test_terminal_shortfall_counts_each_reward_by_what_it_falls_short_of_the_goal():
    """With a positive reward and gamma 1 the terminal rule makes a state with more steps left worth more; by the
    shortfall an early state is worth less than a late one, and an ended episode adds nothing after its goal."""
    ep = (0, [_belief(i) for i in range(4)], [np.array([10.0 * (i + 1)]) for i in range(4)], [0.5, 0.9, 0.95, 0.97])
    config = {"train_returns": "terminal_shortfall", "terminal_goal_reward": 1.0}
    cut = experience_from_sequences([ep], 1.0, config, [FLAGS])
    np.testing.assert_allclose(cut.q, [(0.5 - 1) + (0.9 - 1), 0.9 - 1])  # moves 0, 1 stored; 0 after the goal
    terminal = experience_from_sequences([ep], 1.0, {**config, "train_returns": "terminal"}, [FLAGS])
    assert terminal.q[0] > terminal.q[1] and cut.q[0] < cut.q[1]  # the order of the early and the late state
    np.testing.assert_allclose(terminal.q - cut.q, [4.0, 3.0])  # gamma 1: the steps left to T_max (4 and 3)
    never = experience_from_sequences([ep], 0.5, config, [[False] * 5])
    np.testing.assert_allclose(never.q, experience_from_sequences([ep], 0.5).q - np.array([1.875, 1.75, 1.5, 1.0]))
    # the goal of entropy (0): the same as terminal
    neg = _toy_episode()
    np.testing.assert_allclose(experience_from_sequences([neg], 1.0, {"train_returns": "terminal_shortfall"},
                                                         [FLAGS]).q, [-5.0, -2.0])
    with pytest.raises(ValueError, match="terminal flags"):
        experience_from_sequences([ep], 1.0, config)
    # the goal comes from the config, and a given goal must agree with it
    assert experience_from_sequences([ep], 1.0, {"train_returns": "terminal"}, [FLAGS],
                                     goal_reward=1.0).config["terminal_goal_reward"] == 1.0
    with pytest.raises(ValueError, match="disagrees with the config's terminal_goal_reward 1.0"):
        experience_from_sequences([ep], 1.0, config, [FLAGS], goal_reward=0.0)
    figures = Scenario.load("figures").replace(train_returns="terminal_shortfall")
    assert figures.experience_config("c")["terminal_goal_reward"] == 1.0
