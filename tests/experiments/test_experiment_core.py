"""The experiment harness on the real core episode runner with a tiny synthetic 1-D scenario.

``TinyCupsSource`` renders 16x16 images of four "cups" analytically: a letter pattern (A/B) visible
around azimuth 90 and a digit pattern (1/2) around 270, plus a pose code; the object model, the Gaussian
likelihood, the particle filter, training, the kernel-Q policy and the baselines are the core's own.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from avr_nodes import experiments as ex
from avr_nodes.experiments import CoreEpisodeSource, EpisodeParts, Setting, SourceSpec
from avr_nodes.experiments.records import without_volatile

TINY = "test_experiment_core:TinyCupsSource"
NAMES = ("A1", "A2", "B1", "B2")


def _visibility(az: float, centre: float, half_window: float = 75.0) -> float:
    d = abs((az - centre + 180.0) % 360.0 - 180.0)
    return float(np.clip((half_window - d) / 20.0, 0.0, 1.0))


def render(class_name: str, pose: np.ndarray) -> np.ndarray:
    az = float(np.asarray(pose).reshape(-1)[0]) % 360.0
    img = np.full((16, 16), 60.0)
    yy, xx = np.mgrid[0:8, 0:8]
    letter = (yy % 4 < 2) if class_name[0] == "A" else (xx % 4 < 2)
    digit = ((yy + xx) % 4 < 2) if class_name[1] == "1" else ((yy - xx) % 4 < 2)
    img[8:, :8] += 150.0 * _visibility(az, 90.0) * letter
    img[8:, 8:] += 150.0 * _visibility(az, 270.0) * digit
    img[:4, :] += 60.0 * (1.0 + np.cos(np.deg2rad(az)))
    img[4:8, :] += 60.0 * (1.0 + np.sin(np.deg2rad(az)))
    return np.clip(img, 0, 255).astype(np.uint8)


class TinyCupsSource(CoreEpisodeSource):
    def __init__(self, t_max: int = 4, n_particles: int = 360, n_train: int = 3) -> None:
        from avr_nodes.core.types import PoseSpace

        super().__init__()
        self.class_names = NAMES
        self.t_max = t_max
        self.threshold = 0.9
        self.pose_dims = 1
        self.space = PoseSpace(1)
        self.n_particles = n_particles
        self.n_train = n_train
        self._model = None
        self._experience: dict[tuple, object] = {}

    def config(self) -> dict:
        return {"synthetic": "tiny cups", "t_max": self.t_max, "n_particles": self.n_particles}

    def _obs(self):
        from avr_nodes.core.likelihood import GaussianLikelihood
        from avr_nodes.core.model_build import build_model

        if self._model is None:
            self._model = build_model(render, NAMES, self.space, np.arange(0.0, 360.0, 5.0), n_components=6,
                                      n_noisy=4, noise_sigma=0.05, rng=0, progress=False)
        return GaussianLikelihood(self._model)

    def build_parts(self, setting: Setting) -> EpisodeParts:
        from avr_nodes.core.episode import RenderEnvironment
        from avr_nodes.core.fusion import ParticleFilter
        from avr_nodes.core.policy import make_policy
        from avr_nodes.core.rewards import make_reward
        from avr_nodes.core.termination import Termination
        from avr_nodes.core.training import train_experience

        obs = self._obs()
        env = RenderEnvironment(render, NAMES, self.space, 1.0, rng=0)
        term = Termination(self.threshold, self.t_max, len(NAMES))
        pf = ParticleFilter(NAMES, self.space, self.n_particles, 1.0, rng=0)
        if setting.policy == "rl":
            gamma = 0.0 if setting.gamma is None else setting.gamma
            key = (gamma, setting.n_train)
            if key not in self._experience:
                self._experience[key] = train_experience(env, obs, pf, make_reward("entropy"), term,
                                                         setting.n_train or self.n_train, gamma,
                                                         np.random.default_rng(1), progress=False)
            policy = make_policy("rl", experience=self._experience[key],
                                 kernel_width=10.0 if setting.kernel_width is None else setting.kernel_width)
        else:
            policy = make_policy(setting.policy, observation_model=obs,
                                 **({"n_hypotheses": 4, "n_support": 64} if setting.policy == "info_gain" else {}))
        return EpisodeParts(env, obs, pf, policy, term)


SETTINGS = [Setting("rl", gamma=0.0, kernel_width=10.0).with_groups("table1"),
            Setting("random").with_groups("table1"), Setting("info_gain").with_groups("table1")]


def test_record_from_real_episode_has_t_max_rows_and_true_class_pose_error():
    src = TinyCupsSource()
    rec = src.run(Setting("random"), 2, 0, ex.episode_seed(0, 2, 0))
    assert rec.probs.shape == (4, 4) and rec.class_index == 2
    np.testing.assert_allclose(rec.probs.sum(axis=1), 1.0)
    assert rec.pose_error is not None and rec.pose_error.shape == (4, 1)
    assert np.all((rec.pose_error >= 0) & (rec.pose_error <= 180))
    assert rec.pose_error_true_class is not None and rec.pose_error_true_class.shape == (4, 1)
    assert rec.moves is not None and rec.moves.shape == (3, 1)
    # same seed, same episode; another seed, another episode
    again = src.run(Setting("random"), 2, 0, ex.episode_seed(0, 2, 0))
    np.testing.assert_array_equal(rec.probs, again.probs)
    other = src.run(Setting("random"), 2, 0, ex.episode_seed(1, 2, 0))
    assert not np.array_equal(rec.moves, other.moves)


def test_record_from_result_wraps_azimuth_error_and_checks_length():
    from avr_nodes.core.episode import EpisodeResult, StepRecord
    from avr_nodes.core.types import Belief, PoseSpace

    space = PoseSpace(1)
    b = Belief(("a", "b"), np.array([0, 0, 1]), np.array([[350.0], [10.0], [180.0]]), np.array([0.25, 0.25, 0.5]),
               space)
    steps = [StepRecord(1, None, np.array([5.0]), b.class_probabilities(), 1, 0.5, np.array([180.0]), belief=b),
             StepRecord(2, np.array([10.0]), np.array([358.0]), b.class_probabilities(), 1, 0.5, np.array([180.0]),
                        belief=b)]
    res = EpisodeResult(0, np.array([5.0]), steps, "t_max")
    rec = ex.record_from_result(res, 7, 2)
    # the true class 0 has a circular mean at 0 degrees: errors 5 and 2 (across the wrap), not 355/358
    np.testing.assert_allclose(rec.pose_error_true_class[:, 0], [5.0, 2.0], atol=1e-9)
    # the reported (top class 1) estimate at 180: errors 175 and 178
    np.testing.assert_allclose(rec.pose_error[:, 0], [175.0, 178.0], atol=1e-9)
    np.testing.assert_allclose(rec.probs[0], [0.5, 0.5])
    with pytest.raises(RuntimeError, match="T_max"):
        ex.record_from_result(res, 7, 3)


def test_tiny_end_to_end_on_the_core_runner_same_with_one_and_two_workers(tmp_path):
    spec = SourceSpec(TINY)
    one = ex.run_experiment(spec, SETTINGS, 2, seed=5, workers=1, progress=False, scenario="tiny")
    two = ex.run_experiment(spec, SETTINGS, 2, seed=5, workers=2, progress=False, scenario="tiny")
    assert without_volatile(one) == without_volatile(two)
    pols = one["policies"]
    assert set(pols) == {"rl(gamma=0,D=10)", "random", "info_gain"}
    for e in pols.values():
        assert e["episodes"] == 8 and len(e["rate_at_t"]) == 4
        assert e["undecided"] + sum(e["views_histogram"]) == 8
        assert all(0.0 <= r <= 1.0 for r in e["rate_at_t"])
    # common random numbers: every setting starts from the same poses, so t = 1 agrees exactly
    assert pols["random"]["rate_at_t"][0] == pols["info_gain"]["rate_at_t"][0] == pols["rl(gamma=0,D=10)"][
        "rate_at_t"][0]
    paths = ex.write_outputs(one, tmp_path)
    assert json.loads((tmp_path / "summary.json").read_text())["policies"]["random"]["episodes"] == 8
    assert any(p.suffix == ".png" for p in paths)
