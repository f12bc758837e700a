"""Rewards (5.3) and termination (2.1): analytic values on uniform and collapsed beliefs."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.fusion import ParticleFilter
from avr_nodes.core.rewards import REWARDS, grid_entropy, make_reward
from avr_nodes.core.termination import Termination
from avr_nodes.core.types import Belief, PoseSpace

NAMES = ("a", "b", "c", "d")


def uniform_1d() -> Belief:
    return ParticleFilter(NAMES, PoseSpace(1), 1440, 1.0, rng=0).belief


def uniform_2d() -> Belief:
    az, el = np.meshgrid(np.arange(0.0, 360.0, 5.0), np.arange(12.5, 80.0, 5.0), indexing="ij")
    pts = np.column_stack([az.ravel(), el.ravel()])
    n = len(pts)
    return Belief(NAMES, np.repeat(np.arange(4), n), np.tile(pts, (4, 1)), np.full(4 * n, 1 / (4 * n)), PoseSpace(2))


def peaked(weights) -> Belief:
    w = np.asarray(weights, float)
    return Belief(NAMES, np.arange(4), [[0.0], [90.0], [180.0], [270.0]], w / w.sum(), PoseSpace(1))


def test_entropy_of_uniform_belief_is_log_volume():
    assert make_reward("entropy")(uniform_1d(), False) == pytest.approx(-np.log(4 * 360), abs=1e-6)
    assert make_reward("entropy", azimuth_step=2.0)(uniform_1d(), False) == pytest.approx(-np.log(4 * 360), abs=1e-6)
    r2 = make_reward("entropy")(uniform_2d(), False)
    assert r2 == pytest.approx(-np.log(4 * 360 * 70), abs=1e-3)


def test_entropy_mc_of_uniform_belief_and_seed():
    r = make_reward("entropy_mc", n_samples=2000, seed=3)
    v = r(uniform_1d(), False)
    assert v == pytest.approx(-np.log(4 * 360), abs=1e-4)
    b = peaked([1, 2, 3, 4])
    assert make_reward("entropy_mc", seed=5)(b, False) == make_reward("entropy_mc", seed=5)(b, False)


def test_entropy_of_gaussian_components_matches_mc():
    # four well separated 1-D Gaussians of sigma 3 with class weights p: H = H(p) + 0.5 log(2 pi e 9)
    b = peaked([1, 2, 3, 4])
    p = np.array([1, 2, 3, 4]) / 10
    h = -(p * np.log(p)).sum() + 0.5 * np.log(2 * np.pi * np.e * 9.0)
    assert grid_entropy(b, bandwidth=3.0) == pytest.approx(h, abs=2e-3)
    assert make_reward("entropy_mc", n_samples=20000, bandwidth=3.0)(b, False) == pytest.approx(-h, abs=0.02)
    # more certain -> larger reward
    assert make_reward("entropy")(peaked([1, 1, 1, 97]), False) > make_reward("entropy")(b, False)


def test_class_certainty_and_inter_class_distance():
    cert = make_reward("class_certainty")
    icd = make_reward("inter_class_distance")
    assert cert(uniform_1d(), False) == pytest.approx(0.25)
    assert cert(peaked([1, 2, 3, 4]), False) == pytest.approx(0.4)
    assert icd(peaked([1, 2, 3, 4]), False) == pytest.approx(0.1)
    assert icd(uniform_1d(), False) == pytest.approx(0.0)
    rng = np.random.default_rng(0)
    for _ in range(20):
        b = peaked(rng.dirichlet(np.full(4, 0.3)) + 1e-12)
        assert 0.25 - 1e-12 <= cert(b, False) <= 1.0
        assert 0.0 <= icd(b, False) <= 1.0


def test_end_value_and_action_cost():
    r = make_reward("end_value", C=5.0)
    b = uniform_1d()
    assert r(b, True) == 5.0 and r(b, False) == 0.0
    rc = make_reward("class_certainty", action_cost=0.01)
    assert rc(b, False, np.array([30.0])) == pytest.approx(0.25 - 0.3)
    assert rc(b, False, np.array([350.0])) == pytest.approx(0.25 - 0.1)  # a 350-degree move is 10 degrees
    assert rc(b, False) == pytest.approx(0.25)
    with pytest.raises(ValueError, match="C > 0"):
        make_reward("end_value", C=0.0)


def test_registry_and_errors():
    assert set(REWARDS) == {"entropy", "entropy_mc", "class_certainty", "inter_class_distance", "end_value"}
    with pytest.raises(ValueError, match="known rewards: class_certainty, end_value, entropy"):
        make_reward("information")
    with pytest.raises(ValueError, match="bad parameters"):
        make_reward("class_certainty", C=1.0)
    with pytest.raises(ValueError, match="action_cost"):
        make_reward("entropy", action_cost=-1.0)


def test_termination():
    term = Termination(0.9, t_max=3)
    d = term.check(uniform_1d(), 1)
    assert not d.done and d.reason == "" and d.certainty == pytest.approx(0.25)
    assert term.check(uniform_1d(), 3).reason == "t_max"
    d = term.check(peaked([1, 1, 1, 97]), 1)
    assert d.done and d.reason == "certainty" and d.top_class == 3 and d.certainty == pytest.approx(0.97)
    assert term.check(peaked([1, 1, 1, 97]), 5).reason == "certainty"
    with pytest.raises(ValueError, match=r"\(0.25, 1\]"):
        Termination(0.25, n_classes=4)
    with pytest.raises(ValueError, match=r"1/k"):
        Termination(1.5)
    with pytest.raises(ValueError, match="t_max"):
        Termination(0.9, t_max=0)
    with pytest.raises(ValueError, match=r"\(0.25, 1\]"):
        Termination(0.2).check(uniform_1d(), 1)
