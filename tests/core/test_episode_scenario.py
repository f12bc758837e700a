"""Scenario files (paper section 6) and the cached model / experience pipeline."""
from __future__ import annotations

import logging

import numpy as np
import pytest

from avr_nodes.assembly import Pipeline
from avr_nodes.core.episode import run_episode
from avr_nodes.core.scenario import SCENARIO_NAMES, Scenario


def test_paper_scenarios_load_with_the_paper_values():
    cups, figures, clutter = (Scenario.load(n) for n in SCENARIO_NAMES)
    assert (cups.dims, len(cups.model_azimuths()), cups.n_components, cups.likelihood) == (1, 360, 10, "gaussian")
    assert (cups.n_particles, cups.n_train_episodes, cups.t_max, cups.motion_sigma_deg, cups.reward) == (
        1440, 10, 8, 1.0, "entropy")
    assert (figures.dims, figures.likelihood, figures.n_particles, figures.n_train_episodes) == (2, "gibbs", 6720, 25)
    assert figures.reward == "class_certainty" and figures.image_noise_sigma > 0
    assert (clutter.features, len(clutter.wavelet_shifts()), clutter.t_max, clutter.n_train_episodes) == (
        "wavelet", 25, 6, 50)
    assert (clutter.n_particles, clutter.kernel_width_d, clutter.gamma) == (1200, 100.0, 0.0)
    # D in tenths of a nat (the unit in which the paper's 2..50 works), training to the class certainty
    for s in (Scenario.load("cups"), Scenario.load("figures"), clutter):
        assert (s.ekl_distance_scale, s.train_returns) == (10.0, "terminal_shortfall")
    assert len(clutter.model_azimuths()) * len(clutter.model_elevations()) == 36 * 8
    assert cups.name == "cups" and figures.space.dims == 2


def test_round_trip_through_a_parameter_file(tmp_path):
    s = Scenario.load("figures").replace(name="mine", gamma=0.5)
    path = s.save(tmp_path / "mine.yaml")
    assert path.read_text().startswith("/**:")
    back = Scenario.load(path)
    assert back == s


@pytest.mark.parametrize("key, value, words", [
    ("kernel_width_d", 0.0, "kernel width D"),
    ("kernel_width_d", -2.0, "kernel_width_d"),
    ("t_max", 0, "T_max"),
    ("n_particles", 0, "n_particles"),
    ("reward", "happiness", "entropy"),
    ("policy", "greedy", "rl, random, info_gain"),
    ("certainty_threshold", 0.2, "(0.25, 1]"),
    ("certainty_threshold", 1.5, "certainty_threshold"),
    ("gamma", 1.5, "gamma"),
    ("dims", 3, "dims"),
    ("ekl", "exact", "fast, faithful"),
    ("n_noisy", 0, "gaussian likelihood needs statistics"),
    ("model_azimuth_step_deg", 7.0, "divides 360"),
    ("between_class_components", 10, "< n_components (10)"),
])
def test_invalid_parameters_are_named_with_their_range(key, value, words):
    """Checked when the scenario is made, or (what needs the number of classes k: cups has 4) by
    ``check_classes``, which the composition root calls with the object set's classes before building."""
    with pytest.raises(ValueError) as err:
        Scenario.load("cups").replace(**{key: value}).check_classes(("A1", "A2", "B1", "B2"))
    assert key in str(err.value) and words in str(err.value)


def test_class_dependent_parameters_are_checked_with_the_object_sets_classes(tmp_path):
    pytest.importorskip("pybullet")
    few = Scenario.load("cups").replace(n_particles=3)  # 3 particles cannot hold 4 classes
    assert Scenario.load("figures").replace(n_particles=3).check_classes(("a", "b")) is not None
    with pytest.raises(ValueError, match=r"n_particles = 3 .*the number of classes \(4\)"):
        Pipeline(few, cache_dir=tmp_path, progress=False)
    with pytest.raises(ValueError, match="unknown object set 'mugs'"):
        Pipeline(Scenario.load("cups").replace(object_set="mugs"), cache_dir=tmp_path, progress=False)


def test_file_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere.yaml"):
        Scenario.load(tmp_path / "nowhere.yaml")
    bad = tmp_path / "flat.yaml"
    bad.write_text("object_set: cups\n")
    with pytest.raises(ValueError, match="ros__parameters"):
        Scenario.load(bad)
    typo = tmp_path / "typo.yaml"
    typo.write_text("/**:\n  ros__parameters:\n    n_partcles: 10\n")
    with pytest.raises(ValueError, match="n_partcles"):
        Scenario.load(typo)
    zero = tmp_path / "zero.yaml"
    zero.write_text("/**:\n  ros__parameters:\n    t_max: 0\n")
    with pytest.raises(ValueError, match=r"zero.yaml.*t_max"):
        Scenario.load(zero)


TINY = dict(name="tiny", image_width=32, image_height=32, model_azimuth_step_deg=10.0, n_components=4, n_noisy=4,
            n_particles=144, n_train_episodes=1, t_max=3, ekl_azimuth_step_deg=5.0)


@pytest.mark.sim
def test_pipeline_builds_caches_and_runs(tmp_path, caplog):
    pytest.importorskip("pybullet")
    scenario = Scenario.load("cups").replace(**TINY)
    with caplog.at_level(logging.INFO, logger="avr_nodes.assembly"):
        first = Pipeline(scenario, cache_dir=tmp_path, progress=False)
        model = first.model()
        base = first.experience()
    assert "building the object model" in caplog.text and "training the experience base" in caplog.text
    # one training episode per class, T_max - 1 moves at most (it ends at the class certainty)
    assert model.features.shape[:2] == (4, 36) and 0 < base.size <= 4 * 1 * 2
    assert base.config["model_checksum"] == model.checksum
    # a second pipeline loads both from the cache
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="avr_nodes.assembly"):
        again = Pipeline(scenario, cache_dir=tmp_path, progress=False)
        loaded = again.experience()
    # the trained base is the cached file's content: same particles, same decisions in either case
    for name in ("q", "poses", "weights", "actions", "classes"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(base, name))
    assert "loading the object model" in caplog.text and "loading the experience base" in caplog.text
    assert "building" not in caplog.text and "training" not in caplog.text
    # other settings, other cache files
    other = Pipeline(scenario.replace(gamma=0.5), cache_dir=tmp_path, progress=False)
    assert other.experience_path() != first.experience_path() and other.model_path() == first.model_path()
    assert Pipeline(scenario.replace(n_components=3), cache_dir=tmp_path, progress=False).model_path() != \
        first.model_path()
    # an episode with each policy
    for name in ("rl", "random", "info_gain"):
        env = first.make_environment("views", seed=1)
        res = run_episode(env, first.observation_model(), first.make_filter(2), first.make_policy(name),
                          first.termination(), 2, np.array([100.0]), np.random.default_rng(0))
        assert 1 <= res.n_views <= 3 and res.final.class_probabilities.sum() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="views, sim"):
        first.make_environment("dream")
    with pytest.raises(ValueError, match="rl, random, info_gain"):
        first.make_policy("greedy")
    # an explicit experience file that does not match is refused and left untouched
    explicit = tmp_path / "mine.npz"
    base.save(explicit)
    before = explicit.read_bytes()
    with pytest.raises(ValueError, match=r"mine.npz.*gamma"):
        Pipeline(scenario.replace(gamma=1.0), cache_dir=tmp_path, progress=False, experience_file=explicit).experience()
    assert explicit.read_bytes() == before
    first.close()


@pytest.mark.sim
def test_pipeline_runs_an_episode_in_the_arm_simulator(tmp_path):
    pytest.importorskip("pybullet")
    pytest.importorskip("avr_sim.simulator")
    from avr_nodes.core.episode import Environment

    pipe = Pipeline(Scenario.load("cups").replace(**TINY), cache_dir=tmp_path, progress=False)
    env = pipe.make_environment("sim", seed=3)
    res = run_episode(env, pipe.observation_model(), pipe.make_filter(1), pipe.make_policy("random"),
                      pipe.termination(), 1, np.array([40.0]), np.random.default_rng(0))
    assert isinstance(env, Environment) and env.space == pipe.scenario.space
    assert 1 <= res.n_views <= 3
    assert abs(((res.steps[0].true_pose[0] - 40.0) + 180) % 360 - 180) < 10.0
    pipe.close()


@pytest.mark.sim
def test_pipeline_2d_gibbs_with_estimated_mu(tmp_path, caplog):
    pytest.importorskip("pybullet")
    scenario = Scenario.load("figures").replace(
        name="tiny2d", image_width=32, image_height=32, model_azimuth_step_deg=30.0, model_elevation_step_deg=17.5,
        n_particles=400, n_train_episodes=1, t_max=3, gibbs_mu=0.0)  # 0: the automatic (calibrated) mu
    pipe = Pipeline(scenario, cache_dir=tmp_path, progress=False)
    with caplog.at_level(logging.INFO, logger="avr_nodes.assembly"):
        mu = pipe.gibbs_mu(n_samples=24)
    assert 1e-4 < mu < 1e4 and "calibrated on 24 labelled training views" in caplog.text
    assert pipe.gibbs_mu() == mu  # estimated once, seeded
    assert Pipeline(scenario, cache_dir=tmp_path, progress=False).gibbs_mu(n_samples=24) == mu
    base = pipe.experience()
    assert 0 < base.size <= 4 * 2 and base.space.dims == 2
    # the scenario's rule counts each class-certainty reward by its shortfall from the goal 1: returns in (-1, 0]
    # (gamma 0: one reward) instead of the rewards themselves in [1/k, 1]
    assert base.config["train_returns"] == "terminal_shortfall"
    assert np.all((base.q > -1.0) & (base.q <= 0.0))
    res = run_episode(pipe.make_environment("views", seed=1), pipe.observation_model(), pipe.make_filter(2),
                      pipe.make_policy("rl"), pipe.termination(), 1, np.array([100.0, 40.0]), np.random.default_rng(0))
    lo, hi = scenario.elevation_min_deg, scenario.elevation_max_deg
    assert all(lo <= s.true_pose[1] <= hi for s in res.steps)
    pipe.close()
