"""The Gymnasium environment (avr_nodes.gym): registration, spaces, check_env, vector env, seeding, episode end."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import avr_nodes.gym  # noqa: F401  (registers the id)
from avr_nodes.assembly import SharedParts
from avr_nodes.gym import ENV_ID, ActiveRecognitionEnv

REPO = Path(__file__).resolve().parents[2]
#: cups with model views every 6 degrees: a model build of a few seconds
QUICK = {"model_azimuth_step_deg": 6.0, "n_noisy": 4}


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("gym_cache")


@pytest.fixture(scope="module")
def shared():
    parts = SharedParts()
    yield parts
    parts.close()


def make(cache, shared, **kw):
    return gymnasium.make(ENV_ID, scenario="cups", overrides=dict(QUICK, **kw.pop("overrides", {})),
                          cache_dir=cache, shared=shared, **kw)


def test_import_registers_the_id_and_the_spaces_have_the_documented_shapes(cache, shared):
    assert ENV_ID in gymnasium.registry
    env = make(cache, shared)
    obs_space, act = env.observation_space, env.action_space
    assert obs_space["class_probabilities"].shape == (4,)
    assert obs_space["pose"].shape == (4, 36)
    assert act.shape == (1,) and act.low[0] == -180 and act.high[0] == 180
    obs, info = env.reset(seed=1)
    assert obs in obs_space
    np.testing.assert_allclose(obs["pose"].sum(axis=1), obs["class_probabilities"], atol=1e-5)
    assert abs(float(obs["class_probabilities"].sum()) - 1.0) < 1e-5
    assert {"t", "true_class", "top_class", "certainty", "pose_estimate", "true_pose", "travel_rad"} <= set(info)
    assert info["t"] == 1


def test_check_env_passes(cache, shared):
    env = ActiveRecognitionEnv("cups", overrides=QUICK, cache_dir=cache, shared=shared)
    check_env(env, skip_render_check=True)


def test_two_dimensional_scenario_has_a_two_axis_move_and_pose_grid(cache, shared):
    env = make(cache, shared, overrides={"dims": 2, "model_azimuth_step_deg": 20.0, "model_elevation_step_deg": 35.0},
               elevation_bins=5)
    assert env.observation_space["pose"].shape == (4, 36, 5)
    assert env.action_space.shape == (2,)
    assert env.action_space.high[1] == pytest.approx(70.0)
    obs, _ = env.reset(seed=0)
    obs, r, *_ = env.step(np.array([30.0, 20.0], np.float32))
    assert obs in env.observation_space and np.isfinite(r)


def _rollout(env, seed, n=30):
    rewards, classes = [], []
    obs, info = env.reset(seed=seed)
    act_rng = np.random.default_rng(99)
    classes.append(info["true_class"])
    for _ in range(n):
        obs, r, term, trunc, info = env.step(act_rng.uniform(-180, 180, size=1).astype(np.float32))
        rewards.append(r)
        if term or trunc:
            obs, info = env.reset()
            classes.append(info["true_class"])
    return rewards, classes, obs


def test_one_seed_gives_identical_rewards_and_another_seed_other_ones(cache, shared):
    env = make(cache, shared)
    a, ca, oa = _rollout(env, 7)
    b, cb, ob = _rollout(make(cache, shared), 7)
    assert a == b and ca == cb
    np.testing.assert_array_equal(oa["pose"], ob["pose"])
    c, _, _ = _rollout(env, 8)
    assert a != c


def test_terminated_at_certainty_truncated_at_t_max(cache, shared):
    env = make(cache, shared, overrides={"t_max": 3})
    ends = set()
    for seed in range(6):
        env.reset(seed=seed)
        for t in range(2, 4):
            _, _, term, trunc, info = env.step(np.array([90.0], np.float32))
            if term and info["t"] == 1:  # certain at the first view: ended without a move
                break
            assert info["t"] == t
            if term:
                assert info["certainty"] >= 0.9
                ends.add("certainty")
                break
            if trunc:
                assert t == 3 and info["certainty"] < 0.9
                ends.add("t_max")
                break
        else:
            pytest.fail("the episode went on past T_max")
    assert ends  # at least one kind of end seen (both, with these seeds)


def test_reset_options_fix_class_and_start_pose(cache, shared):
    env = make(cache, shared)
    _, info = env.reset(seed=0, options={"class_index": 2, "start_pose": [45.0]})
    assert info["true_class"] == 2
    assert abs(float(info["true_pose"][0]) - 45.0) < 1e-9
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"klass": 1})


def test_sync_vector_env_steps_and_autoresets(cache, shared):
    venv = gymnasium.vector.SyncVectorEnv([lambda: make(cache, shared) for _ in range(2)])
    obs, _ = venv.reset(seed=[3, 4])
    assert obs["pose"].shape == (2, 4, 36)
    for _ in range(12):
        obs, rew, term, trunc, _ = venv.step(venv.action_space.sample())
        assert rew.shape == (2,) and np.all(np.isfinite(rew))
    venv.close()


def test_the_gym_module_imports_no_rclpy():
    code = ("import sys, avr_nodes.gym, gymnasium\n"
            "assert 'rclpy' not in sys.modules, 'avr_nodes.gym imported rclpy'\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env={"PYTHONPATH": f"{REPO / 'avr_nodes'}:{REPO / 'sim'}", "PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr


def test_with_an_arm_info_reports_travel_and_the_reward_charges_it(cache, shared):
    free = make(cache, shared, overrides={"arm": "panda_turntable"})
    paid = make(cache, shared, overrides={"arm": "panda_turntable", "travel_cost_per_rad": 0.5})
    free.reset(seed=5, options={"class_index": 0, "start_pose": [100.0]})
    paid.reset(seed=5, options={"class_index": 0, "start_pose": [100.0]})
    _, r_free, *_, info = free.step(np.array([60.0], np.float32))
    _, r_paid, *_, info_paid = paid.step(np.array([60.0], np.float32))
    assert info["travel_rad"] > 0 and info["duration_s"] > 0
    assert info_paid["travel_rad"] == pytest.approx(info["travel_rad"])
    assert r_paid == pytest.approx(r_free - 0.5 * info["travel_rad"])
    _, info0 = make(cache, shared).reset(seed=5)
    assert info0["travel_rad"] is None


def test_the_pipeline_builds_info_gain_cost_only_with_an_arm(cache, shared):
    from avr_nodes.core.policy import InformationGainCostPolicy

    with pytest.raises(ValueError, match="needs an arm"):
        make(cache, shared).unwrapped.pipeline.make_policy("info_gain_cost")
    pipe = make(cache, shared, overrides={"arm": "panda_turntable", "travel_cost_per_rad": 0.2}).unwrapped.pipeline
    pol = pipe.make_policy("info_gain_cost", n_hypotheses=4, n_support=64)
    assert isinstance(pol, InformationGainCostPolicy) and pol.travel_cost_per_rad == 0.2
    env = make(cache, shared, overrides={"arm": "panda_turntable", "travel_cost_per_rad": 0.2})
    env.reset(seed=2)
    a = pol.select(env.unwrapped.episode.belief, np.random.default_rng(0))
    assert a.shape == (1,) and -180 < a[0] <= 180
