"""Condensation particle filter (Eq. 13-16): prior, resampling, Eq. 15 transition, weighting."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.fusion import ParticleFilter, pose_estimates, residual_resample, systematic_resample
from avr_nodes.core.types import Belief, PoseSpace

NAMES = ("a", "b", "c", "d")


def test_uniform_prior_1d_is_one_degree_grid():
    pf = ParticleFilter(NAMES, PoseSpace(1), 1440, 1.0, rng=0)
    b = pf.belief.validate()
    assert np.bincount(b.classes).tolist() == [360] * 4
    assert np.array_equal(np.sort(b.poses[b.classes == 2, 0]), np.arange(360.0))
    assert pf.class_probabilities() == pytest.approx([0.25] * 4)


def test_uniform_prior_2d_spreads_over_band():
    space = PoseSpace(2)
    pf = ParticleFilter(NAMES, space, 6720, [1.0, 1.0], rng=0)
    b = pf.belief.validate()
    el = b.poses[b.classes == 0, 1]
    assert el.min() >= 10 and el.max() <= 80
    # evenly spread: each 10-degree elevation band and each 90-degree azimuth quadrant gets its share
    assert np.histogram(el, bins=7, range=(10, 80))[0] == pytest.approx([240] * 7, abs=3)
    az = b.poses[b.classes == 0, 0]
    assert np.histogram(az, bins=4, range=(0, 360))[0].tolist() == [420] * 4


@pytest.mark.parametrize("fn", [systematic_resample, residual_resample])
def test_resampling_is_proportional(fn):
    w = np.array([0.5, 0.25, 0.125, 0.125])
    idx = fn(w, np.random.default_rng(0), 8000)
    assert np.bincount(idx, minlength=4) / 8000 == pytest.approx(w, abs=1e-3)  # both are low variance


def test_predict_follows_equation_15():
    space = PoseSpace(2)
    pf = ParticleFilter(("a",), space, 20000, [2.0, 1.0], rng=3)
    pf.set_belief(Belief(("a",), np.zeros(20000, int), np.tile([[350.0, 40.0]], (20000, 1)), np.full(20000, 5e-5),
                         space))
    pf.predict([20.0, 5.0])
    d = space.difference(pf.poses, np.array([10.0, 45.0]))
    assert d.mean(axis=0) == pytest.approx([0.0, 0.0], abs=0.05)
    assert d.std(axis=0) == pytest.approx([2.0, 1.0], rel=0.03)
    assert pf.poses[:, 0].min() >= 0 and pf.poses[:, 0].max() < 360
    pf.predict([0.0, 60.0])  # beyond the band: reflected, never outside
    assert pf.poses[:, 1].min() >= 10 and pf.poses[:, 1].max() <= 80
    with pytest.raises(ValueError, match="move"):
        pf.predict([1.0])


def test_update_normalises_and_survives_zero_likelihood():
    pf = ParticleFilter(NAMES, PoseSpace(1), 1440, 1.0, rng=0)
    ll = np.where(pf.classes == 1, -1000.0, -1001.0)  # large magnitudes: log-sum-exp keeps it exact
    assert pf.update(ll)
    p = pf.class_probabilities()
    assert p.sum() == pytest.approx(1.0)
    assert p[1] / p[0] == pytest.approx(np.e)
    before = pf.weights.copy()
    for bad in (np.full(1440, -np.inf), np.full(1440, np.nan)):
        assert not pf.update(bad)
        assert not pf.last_update_informative
        assert np.array_equal(pf.weights, before)
        assert np.all(np.isfinite(pf.weights))
    assert pf.n_uninformative_updates == 2
    with pytest.raises(ValueError, match="shape"):
        pf.update(np.zeros(3))


def test_pose_estimates_circular_mean():
    b = Belief(("a", "b", "c"), [0, 0, 1, 1], [[350.0, 20.0], [10.0, 40.0], [90.0, 30.0], [100.0, 50.0]],
               [0.25, 0.25, 0.1, 0.4], PoseSpace(2))
    est = pose_estimates(b)
    assert est[0] == pytest.approx([0.0, 30.0], abs=1e-9) or est[0] == pytest.approx([360.0, 30.0], abs=1e-9)
    assert est[1, 1] == pytest.approx(46.0)
    assert np.all(np.isnan(est[2]))


def _synthetic_loglik(true_class, true_pose, space):
    # a likelihood that prefers the true class and the true pose but is ambiguous in one view
    def fn(classes, poses):
        d = space.difference(poses, true_pose)
        return -0.5 * np.sum((d / 15.0) ** 2, axis=1) + np.where(classes == true_class, 0.3, 0.0)
    return fn


@pytest.mark.parametrize("resampling", ["systematic", "residual"])
def test_filter_converges_and_is_reproducible(resampling):
    space = PoseSpace(1)

    def run(seed):
        pf = ParticleFilter(NAMES, space, 1440, 1.0, rng=seed, resampling=resampling)
        pose = np.array([100.0])
        pf.step(None, _synthetic_loglik(2, pose, space))
        for move in (30.0, -50.0, 90.0, 10.0, 45.0):
            pose = space.wrap(pose + move)
            pf.step([move], _synthetic_loglik(2, pose, space))
        return pf, pose

    pf, pose = run(5)
    assert np.argmax(pf.class_probabilities()) == 2
    # each of the 6 views favours the true class by exp(0.3) at equal pose fit: Eq. 16 gives exactly
    expected = np.exp(1.8) / (np.exp(1.8) + 3.0)
    assert pf.class_probabilities()[2] == pytest.approx(expected, abs=0.03)
    assert abs(space.difference(pf.pose_estimates()[2], pose)[0]) < 3.0
    pf2, _ = run(5)
    assert np.array_equal(pf.poses, pf2.poses) and np.array_equal(pf.weights, pf2.weights)


def test_bad_parameters_are_rejected():
    with pytest.raises(ValueError, match="motion_sigma"):
        ParticleFilter(NAMES, PoseSpace(2), 100, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="resampling"):
        ParticleFilter(NAMES, PoseSpace(1), 100, 1.0, resampling="stratified-ish")
    with pytest.raises(ValueError, match="n_particles"):
        ParticleFilter(NAMES, PoseSpace(1), 2, 1.0)


def test_update_normaliser_is_bit_identical_to_scipy_logsumexp():
    """The filter's own log-sum-exp (no array-API dispatch) gives scipy's bits: the weights do not change."""
    from scipy.special import logsumexp

    from avr_nodes.core.fusion import _logsumexp

    rng = np.random.default_rng(0)
    for i in range(3000):
        n = int(rng.integers(1, 2000))
        a = rng.normal(0.0, [1e-3, 1.0, 30.0, 1e4][i % 4], n) + rng.normal(0.0, 100.0)
        if i % 3 == 0:
            a[rng.random(n) < 0.3] = -np.inf
        if i % 5 == 0:
            a[rng.integers(n)] = a.max()  # a repeated maximum
        if i % 7 == 0:
            a = np.round(a)  # many ties
        if np.isfinite(a.max()):
            assert _logsumexp(a) == float(logsumexp(a))
