"""The episode runner and the render-function environment (no ROS)."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.episode import Environment, RenderEnvironment, run_episode
from avr_nodes.core.fusion import ParticleFilter
from avr_nodes.core.policy import RandomPolicy
from avr_nodes.core.rewards import make_reward
from avr_nodes.core.termination import Termination
from avr_nodes.core.types import PoseSpace

NAMES = ("p", "q")


class PoseAndClassModel:
    """Features (cos az, sin az, class mark * strength); strength 0 makes the class invisible."""

    def __init__(self, strength: float) -> None:
        self.strength = strength

    def mean(self, classes, poses):
        az = np.deg2rad(np.asarray(poses, dtype=np.float64).reshape(len(np.atleast_1d(classes)), -1)[:, 0])
        mark = np.where(np.asarray(classes).reshape(-1) == 0, 1.0, -1.0) * self.strength
        return np.column_stack([np.cos(az), np.sin(az), mark])

    def render(self, name, pose):
        return self.mean(np.array([NAMES.index(name)]), np.asarray(pose).reshape(1, -1))[0]

    def observe(self, image):
        return np.asarray(image, dtype=np.float64)

    def log_likelihood(self, features, classes, poses):
        d = self.mean(classes, poses) - features[None, :]
        return -0.5 * np.sum(d * d, axis=1) / 0.2**2


def test_render_environment_moves_with_noise_and_wraps():
    calls = []

    def render(name, pose):
        calls.append((name, pose.copy()))
        return np.full((4, 4), 100, dtype=np.uint8)

    space = PoseSpace(2, (10.0, 80.0))
    env = RenderEnvironment(render, ("a", "b"), space, motion_sigma=0.0, rng=0)
    env.reset(1, np.array([350.0, 70.0]))
    assert isinstance(env, Environment)
    assert calls[-1][0] == "b"
    env.move(np.array([20.0, 20.0]))
    np.testing.assert_allclose(env.true_pose, [10.0, 70.0])  # azimuth wrapped, elevation reflected at 80
    noisy = RenderEnvironment(render, ("a", "b"), space, motion_sigma=[2.0, 1.0], rng=3)
    noisy.reset(0, np.array([100.0, 40.0]))
    noisy.move(np.array([0.0, 0.0]))
    assert not np.allclose(noisy.true_pose, [100.0, 40.0])
    assert np.all(np.abs(noisy.true_pose - [100.0, 40.0]) < 10.0)
    with pytest.raises(ValueError, match="class_index"):
        env.reset(2, np.array([0.0, 40.0]))
    with pytest.raises(ValueError, match="elevation"):
        env.reset(0, np.array([0.0, 5.0]))
    with pytest.raises(RuntimeError, match="before reset"):
        RenderEnvironment(render, ("a",), space).move(np.array([1.0, 0.0]))


def test_image_noise_is_seeded_and_stays_uint8():
    def render(name, pose):
        return np.full((8, 8), 128, dtype=np.uint8)

    imgs = []
    for _ in range(2):
        env = RenderEnvironment(render, ("a",), PoseSpace(1), rng=7, image_noise_sigma=10.0)
        imgs.append(env.reset(0, np.array([0.0])))
    assert imgs[0].dtype == np.uint8 and imgs[0].std() > 3
    np.testing.assert_array_equal(imgs[0], imgs[1])


def _run(strength, run_to_t_max, reward=None, keep=False, t_max=4):
    model = PoseAndClassModel(strength)
    space = PoseSpace(1)
    env = RenderEnvironment(model.render, NAMES, space, motion_sigma=1.0, rng=1)
    pf = ParticleFilter(NAMES, space, 240, motion_sigma=1.0, rng=2)
    return run_episode(env, model, pf, RandomPolicy(), Termination(0.9, t_max), 1, np.array([123.0]),
                       np.random.default_rng(3), run_to_t_max=run_to_t_max, reward=reward, keep_beliefs=keep)


def test_episode_stops_at_certainty():
    res = _run(strength=1.0, run_to_t_max=False)
    assert res.n_views == 1 and res.reason == "certainty" and res.correct
    first = res.steps[0]
    assert first.t == 1 and first.action is None and first.top_class == 1 and first.certainty >= 0.9
    np.testing.assert_allclose(first.true_pose, [123.0])
    assert abs(((first.pose_estimate[0] - 123.0) + 180) % 360 - 180) < 10.0
    assert first.belief is None


def test_episode_runs_to_t_max_when_asked_or_when_uninformative():
    full = _run(strength=1.0, run_to_t_max=True, reward=make_reward("class_certainty"), keep=True)
    assert full.n_views == 4 and full.reason == "certainty"
    assert [s.t for s in full.steps] == [1, 2, 3, 4]
    assert full.actions.shape == (3, 1) and np.all(np.isfinite(full.rewards))
    assert all(s.belief is not None for s in full.steps)
    # the executed pose follows the commanded moves (plus 1-degree noise)
    for prev, cur in zip(full.steps, full.steps[1:]):
        moved = ((cur.true_pose[0] - prev.true_pose[0] - cur.action[0]) + 180) % 360 - 180
        assert abs(moved) < 6.0
    blind = _run(strength=0.0, run_to_t_max=False)
    assert blind.n_views == 4 and blind.reason == "t_max"
    assert blind.final.certainty < 0.9


def test_experience_from_recorded_episodes():
    from avr_nodes.core.training import experience_from_episodes

    res = _run(strength=0.3, run_to_t_max=True, reward=make_reward("class_certainty"), keep=True)
    base = experience_from_episodes([res, res], gamma=0.5, config={"origin": "test"})
    r = res.rewards
    assert base.size == 2 * 3 and base.config == {"origin": "test"}
    assert base.q[0] == pytest.approx(r[0] + 0.5 * r[1] + 0.25 * r[2])
    np.testing.assert_array_equal(base.actions[:3], res.actions)
    np.testing.assert_array_equal(base.weights[1], res.steps[1].belief.weights)
    with pytest.raises(ValueError, match="keep_beliefs"):
        experience_from_episodes([_run(0.3, True, reward=make_reward("class_certainty"))], 0.5)
    with pytest.raises(ValueError, match="reward"):
        experience_from_episodes([_run(0.3, True, keep=True)], 0.5)


def test_experience_from_sequences_is_the_one_builder_and_checks_lengths():
    from avr_nodes.core.training import experience_from_episodes, experience_from_sequences
    from avr_nodes.nodes.planner import GraphEpisode, StepError, experience_from_results
    from avr_nodes.nodes.planner import GraphStep as StepRecord

    res = _run(strength=0.3, run_to_t_max=True, reward=make_reward("class_certainty"), keep=True)
    beliefs = [s.belief for s in res.steps[:-1]]
    moves = [s.action for s in res.steps[1:]]
    a = experience_from_episodes([res], gamma=1.0)
    b = experience_from_sequences([(0, beliefs, moves, res.rewards)], gamma=1.0)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.actions, b.actions)
    with pytest.raises(ValueError, match="do not match"):
        experience_from_sequences([(0, beliefs, moves[:-1], res.rewards)], gamma=1.0)
    # the nodes' training mode builds through the same function: same triples from graph-level records
    graph = GraphEpisode(7, 0, "train", "x", res.start_pose)
    for t, s in enumerate(res.steps):
        graph.steps.append(StepRecord(t + 1, s.action, "x", 0.5, np.zeros(2), s.belief, None, None, None, t,
                                      reward=s.reward))
    c = experience_from_results([graph], 1.0, {})
    np.testing.assert_array_equal(c.q, a.q)
    assert set(c.episode.tolist()) == {7}
    graph.steps[2].reward = None
    with pytest.raises(StepError, match="without a reward"):
        experience_from_results([graph], 1.0, {})
    # train_returns: terminal: the episode ends at its first view of certainty >= the threshold, as in the core
    graph.steps[2].reward = res.steps[2].reward
    for step, certainty in zip(graph.steps, (0.5, 0.6, 0.95, 0.97, 0.4, 0.99, 0.99, 0.99)):
        step.certainty = certainty
    flags = [[c >= 0.9 for c in (0.5, 0.6, 0.95, 0.97, 0.4, 0.99, 0.99, 0.99)][: len(graph.steps)]]
    d = experience_from_results([graph], 1.0, {"train_returns": "terminal"}, threshold=0.9)
    e = experience_from_sequences([(7, beliefs, moves, res.rewards)], 1.0, {"train_returns": "terminal"},
                                  terminal=flags)
    np.testing.assert_array_equal(d.q, e.q)
    assert d.q.size == 2 < c.q.size  # the moves from views 1 and 2; view 3 is terminal
    # the goal value the scenario's base configuration states (class certainty: 1) is the one the returns use
    goal = {"train_returns": "terminal", "terminal_goal_reward": 1.0}
    f = experience_from_results([graph], 1.0, goal, threshold=0.9)
    np.testing.assert_allclose(f.q - d.q, [1.0, 1.0])  # the one move after the terminal view earns 1
    g = experience_from_results([graph], 1.0, {**goal, "train_returns": "terminal_shortfall"}, threshold=0.9)
    np.testing.assert_allclose(g.q, d.q - [2.0, 1.0])  # each reward up to the terminal view counts as r - 1
