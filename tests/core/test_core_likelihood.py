"""Likelihoods (Eq. 5-7) on a synthetic object model, and the full recognition loop converging."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.features import WaveletFeatures
from avr_nodes.core.fusion import ParticleFilter
from avr_nodes.core.likelihood import GaussianLikelihood, GibbsLikelihood
from avr_nodes.core.model_build import build_model
from avr_nodes.core.types import PoseSpace
from support.synthetic_views import SyntheticRenderer, clutter_scene

NAMES = ("cup", "duck", "mug", "can")




RENDER = SyntheticRenderer(NAMES)


@pytest.fixture(scope="module")
def model_1d():
    return build_model(RENDER, NAMES, PoseSpace(1), np.arange(0.0, 360.0, 10.0), n_components=10, n_noisy=12,
                       noise_sigma=0.02, max_shift=0, rng=0, progress=False)


@pytest.fixture(scope="module")
def model_2d():
    return build_model(RENDER, NAMES, PoseSpace(2), np.arange(0.0, 360.0, 15.0), [10.0, 30.0, 50.0, 70.0, 80.0],
                       n_components=10, n_noisy=12, noise_sigma=0.02, max_shift=0, rng=0, progress=False)


def test_gibbs_is_normalised_and_matches_eq5(model_1d):
    lik = GibbsLikelihood(model_1d, mu=0.7)
    d = np.linspace(0.0, 60 * 0.7, 200001)
    assert np.trapezoid(np.exp(lik.log_density_of_distance(d)), d) == pytest.approx(1.0, abs=1e-6)
    obs = lik.observe(RENDER("mug", [200.0]))
    at = lik.log_likelihood_at_views(obs)
    assert at.shape == (4, 36)
    dist = np.linalg.norm(model_1d.features[2, 20] - obs)
    assert at[2, 20] == pytest.approx(-np.log(0.7) - dist / 0.7)
    assert np.unravel_index(np.argmax(at), at.shape) == (2, 20)
    with pytest.raises(ValueError, match="mu"):
        GibbsLikelihood(model_1d, 0.0)


def test_gaussian_peaks_at_true_view_and_interpolates(model_1d):
    lik = GaussianLikelihood(model_1d)
    obs = lik.observe(RENDER("duck", [120.0]))
    at = lik.log_likelihood_at_views(obs)
    assert np.unravel_index(np.argmax(at), at.shape) == (1, 12)
    ll = lik.log_likelihood(obs, [1, 1, 1, 1], [[120.0], [125.0], [122.5], [480.0]])
    assert ll[0] == pytest.approx(at[1, 12])
    assert ll[1] == pytest.approx(0.5 * (at[1, 12] + at[1, 13]))
    assert ll[2] == pytest.approx(0.75 * at[1, 12] + 0.25 * at[1, 13])
    assert ll[3] == pytest.approx(at[1, 12])  # 480 = 120 modulo 360
    # circular: between the last view (350) and the first (0)
    ll = lik.log_likelihood(obs, [0], [[355.0]])
    assert ll[0] == pytest.approx(0.5 * (at[0, 35] + at[0, 0]))
    # continuous in pose: the interpolated likelihood at a pose between views peaks near the true pose
    obs2 = lik.observe(RENDER("duck", [125.0]))
    grid = np.arange(100.0, 150.0, 0.5)[:, None]
    vals = lik.log_likelihood(obs2, np.ones(len(grid), int), grid)
    assert abs(grid[np.argmax(vals), 0] - 125.0) <= 5.0


def test_bilinear_in_2d_and_expected_features(model_2d):
    lik = GaussianLikelihood(model_2d)
    obs = lik.observe(RENDER("can", [45.0, 30.0]))
    at = lik.log_likelihood_at_views(obs)
    assert at.shape == (4, 24, 5)
    assert np.unravel_index(np.argmax(at), at.shape) == (3, 3, 1)
    # (37.5, 40): a quarter of the way from azimuth 30 to 45 and half way from elevation 30 to 50
    v = lik.log_likelihood(obs, [3], [[33.75, 40.0]])[0]
    exp = (0.75 * 0.5 * at[3, 2, 1] + 0.25 * 0.5 * at[3, 3, 1] + 0.75 * 0.5 * at[3, 2, 2] + 0.25 * 0.5 * at[3, 3, 2])
    assert v == pytest.approx(exp)
    ef = lik.expected_features([3, 3], [[45.0, 30.0], [52.5, 30.0]])
    assert ef[0] == pytest.approx(model_2d.stat_mean[3, 3, 1])
    assert ef[1] == pytest.approx(0.5 * (model_2d.stat_mean[3, 3, 1] + model_2d.stat_mean[3, 4, 1]))
    gib = GibbsLikelihood(model_2d, 1.0)
    assert gib.expected_features([3], [[45.0, 30.0]])[0] == pytest.approx(model_2d.features[3, 3, 1])
    # a feature predicted by the model is accepted back as an observation (look-ahead)
    assert np.isfinite(lik.log_likelihood(ef[0], [3], [[45.0, 30.0]])).all()


def test_interpolation_with_minus_inf_neighbour_gives_no_nan(model_1d):
    lik = GibbsLikelihood(model_1d, 1.0)
    at = np.zeros((4, 36))
    at[0, 13] = -np.inf
    vals = lik.interpolate(at, [0, 0, 0], [[120.0], [125.0], [130.0]])
    assert vals[0] == 0.0 and vals[1] == -np.inf and vals[2] == -np.inf
    assert not np.any(np.isnan(vals))


def test_wavelet_gibbs_with_shift_search():
    names = NAMES[:2]
    wf = WaveletFeatures(shifts=[(dy, dx) for dy in (-8, 0, 8) for dx in (-8, 0, 8)])
    m = build_model(RENDER, names, PoseSpace(1), np.arange(0.0, 360.0, 30.0), extractor=wf, progress=False)
    lik = GibbsLikelihood(m, 0.5)
    at = lik.log_likelihood_at_views(lik.observe(RENDER("duck", [90.0])))
    assert at.shape == (2, 12)
    assert np.unravel_index(np.argmax(at), at.shape) == (1, 3)


def _run_episode(lik, space, true_class, start, moves, seed, n_particles):
    rng = np.random.default_rng(seed + 100)
    pf = ParticleFilter(NAMES, space, n_particles, 1.0, rng=seed)
    pose = np.asarray(start, dtype=float)

    def observe(p):
        img = RENDER(NAMES[true_class], p).astype(float) + rng.normal(0, 3.0, (32, 32))
        return lik.observe(np.clip(img, 0, 255).astype(np.uint8))

    obs = observe(pose)
    pf.step(None, lambda c, p: lik.log_likelihood(obs, c, p))
    for mv in moves:
        pose = space.wrap(pose + np.asarray(mv))
        obs = observe(pose)
        pf.step(mv, lambda c, p, o=obs: lik.log_likelihood(o, c, p))
    return pf, pose


@pytest.mark.parametrize("true_class,start", [(1, [47.0]), (3, [301.0])])
def test_filter_on_synthetic_views_converges_to_class_and_pose(model_1d, true_class, start):
    lik = GaussianLikelihood(model_1d)
    space = PoseSpace(1)
    pf, pose = _run_episode(lik, space, true_class, start, [[30.0], [-45.0], [60.0]], 7, 1440)
    probs = pf.class_probabilities()
    assert probs.sum() == pytest.approx(1.0)
    assert np.argmax(probs) == true_class and probs[true_class] > 0.9
    assert abs(space.difference(pf.pose_estimates()[true_class], pose)[0]) < 4.0
    pf2, _ = _run_episode(lik, space, true_class, start, [[30.0], [-45.0], [60.0]], 7, 1440)
    assert np.array_equal(pf.weights, pf2.weights) and np.array_equal(pf.poses, pf2.poses)


def test_filter_2d_converges(model_2d):
    lik = GibbsLikelihood(model_2d, 0.3)
    space = PoseSpace(2)
    pf, pose = _run_episode(lik, space, 2, [200.0, 35.0], [[40.0, 10.0], [-30.0, 15.0], [25.0, -20.0]], 3, 6720)
    probs = pf.class_probabilities()
    assert np.argmax(probs) == 2 and probs[2] > 0.9
    err = space.difference(pf.pose_estimates()[2], pose)
    assert np.all(np.abs(err) < 6.0)


def test_gaussian_variance_floor_and_temperature(model_1d):
    obs = GaussianLikelihood(model_1d).observe(RENDER("duck", [120.0]))
    plain = GaussianLikelihood(model_1d).log_likelihood_at_views(obs)
    tempered = GaussianLikelihood(model_1d, temperature=2.0).log_likelihood_at_views(obs)
    assert tempered == pytest.approx(plain / 2.0)
    floored = GaussianLikelihood(model_1d, variance_floor=0.05).log_likelihood_at_views(obs)
    assert np.unravel_index(np.argmax(floored), floored.shape) == (1, 12)  # same peak, flatter
    assert np.ptp(floored) < 0.5 * np.ptp(plain)
    with pytest.raises(ValueError, match="variance_floor"):
        GaussianLikelihood(model_1d, variance_floor=-1.0)
    with pytest.raises(ValueError, match="temperature"):
        GaussianLikelihood(model_1d, temperature=0.0)


def _two_objects_on_clutter():
    """The scene of ``synthetic_views.clutter_scene``: images {A, B}, A on clutter, A clean."""
    a, b, cluttered, clean = clutter_scene()
    return {"A": a, "B": b}, cluttered, clean


@pytest.mark.parametrize("mu", [0.01, 0.05])
def test_gibbs_posterior_under_clutter_stays_within_the_clipping_bound(mu):
    images, cluttered, clean = _two_objects_on_clutter()
    wf = WaveletFeatures()  # no shift search: the scene is built block-aligned
    model = build_model(lambda name, pose: images[name], ("A", "B"), PoseSpace(1), np.array([0.0, 180.0]),
                        extractor=wf, progress=False)
    lik = GibbsLikelihood(model, mu)

    def log_post(img):
        per_class = np.logaddexp.reduce(lik.log_likelihood_at_views(lik.observe(img)), axis=1)
        return per_class - np.logaddexp.reduce(per_class)

    lp_clean, lp_clutter = log_post(clean), log_post(cluttered)
    assert np.argmax(lp_clean) == 0 and np.argmax(lp_clutter) == 0  # A on clutter is still A
    # the clutter changes each class's distance by at most the factor B = (cap/floor)^(k/n), so the log
    # posterior odds move by at most (B - 1) (d_A + d_B) / mu with the clean distances d
    d_clean = lik.distances_at_views(lik.observe(clean)).min(axis=1)
    changed = np.any(wf.extract(clean) != wf.extract(cluttered), axis=1)
    factor = (wf.distance_cap / wf.distance_floor) ** (changed.sum() / changed.size)
    odds_clean, odds_clutter = lp_clean[0] - lp_clean[1], lp_clutter[0] - lp_clutter[1]
    assert abs(odds_clutter - odds_clean) <= (factor - 1) * d_clean.sum() / mu + 1e-9
    # the paper's Eq. 4 on the same views is certain of the wrong object
    paper = WaveletFeatures(shifts=wf.shifts, distance_floor=1e-12, distance_cap=None)
    pm = build_model(lambda name, pose: images[name], ("A", "B"), PoseSpace(1), np.array([0.0, 180.0]),
                     extractor=paper, progress=False)
    pl = GibbsLikelihood(pm, mu)
    per_class = np.logaddexp.reduce(pl.log_likelihood_at_views(pl.observe(cluttered)), axis=1)
    assert per_class[1] - per_class[0] > np.log(9.0)  # p(B) > 0.9


def _observations(lik, poses, names=NAMES):
    return np.stack([lik.observe(RENDER(names[i % len(names)], [p])) for i, p in enumerate(poses)])


@pytest.mark.parametrize("covariance", ["full", "diag"])
@pytest.mark.parametrize("kwargs", [{}, {"variance_floor": 0.05, "temperature": 2.0}])
def test_gaussian_many_observations_equal_one_at_a_time(covariance, kwargs):
    m = build_model(RENDER, NAMES, PoseSpace(1), np.arange(0.0, 360.0, 10.0), n_components=6, n_noisy=12,
                    noise_sigma=0.02, max_shift=0, rng=0, progress=False, covariance=covariance)
    assert m.covariance == covariance
    lik = GaussianLikelihood(m, **kwargs)
    obs = _observations(lik, [3.0, 47.5, 120.0, 200.0, 311.0, 359.0])
    # far from every view as well: an observation the model has never seen
    obs = np.concatenate([obs, obs[:1] + 5.0])
    many = lik.log_likelihood_at_views_many(obs)
    one = np.stack([lik.log_likelihood_at_views(o) for o in obs])
    assert many.shape == one.shape == (len(obs), 4, 36)
    np.testing.assert_allclose(many, one, rtol=1e-9, atol=1e-9)
    # expected features (the look-ahead's predictions) as the batch
    cls, poses = np.array([0, 1, 2, 3, 1]), np.array([[5.0], [95.0], [182.5], [271.0], [359.5]])
    pred = lik.expected_features(cls, poses)
    np.testing.assert_allclose(lik.log_likelihood_at_views_many(pred),
                               np.stack([lik.log_likelihood_at_views(p) for p in pred]), rtol=1e-9, atol=1e-9)
    with pytest.raises(ValueError, match="features must be"):
        lik.log_likelihood_at_views_many(np.zeros((2, 5)))


def test_gaussian_many_with_shift_copies_takes_the_best_fit(model_1d):
    lik = GaussianLikelihood(model_1d)
    obs = _observations(lik, [10.0, 130.0, 250.0])
    shifted = np.stack([obs, obs + 0.3], axis=1)  # (S, 2 copies, F): best over the copies, as one observation
    many = lik.log_likelihood_at_views_many(shifted)
    one = np.stack([lik.log_likelihood_at_views(o) for o in shifted])
    np.testing.assert_allclose(many, one, rtol=1e-9, atol=1e-9)


def test_gibbs_many_observations_equal_one_at_a_time(model_1d):
    lik = GibbsLikelihood(model_1d, mu=0.7)
    obs = _observations(lik, [0.0, 77.0, 181.0, 300.0])
    np.testing.assert_allclose(lik.log_likelihood_at_views_many(obs),
                               np.stack([lik.log_likelihood_at_views(o) for o in obs]), rtol=1e-9, atol=1e-9)
    wf = WaveletFeatures(shifts=[(dy, dx) for dy in (-8, 0, 8) for dx in (-8, 0, 8)])
    m = build_model(RENDER, NAMES[:2], PoseSpace(1), np.arange(0.0, 360.0, 30.0), extractor=wf, progress=False)
    wl = GibbsLikelihood(m, 0.5)
    wobs = _observations(wl, [20.0, 95.0, 250.0], names=NAMES[:2])
    many = wl.log_likelihood_at_views_many(wobs)
    assert many.shape == (3, 2, 12)
    np.testing.assert_allclose(many, np.stack([wl.log_likelihood_at_views(o) for o in wobs]), rtol=1e-9, atol=1e-9)


def test_interpolate_many_equals_interpolate(model_1d, model_2d):
    for m, poses in ((model_1d, np.array([[0.0], [4.0], [123.4], [355.0], [719.0]])),
                     (model_2d, np.array([[0.0, 10.0], [7.5, 33.0], [200.0, 80.0], [359.0, 12.0], [90.0, 45.0]]))):
        lik = GaussianLikelihood(m)
        rng = np.random.default_rng(1)
        at = rng.normal(size=(3, 4, *m.view_shape))
        at[1, 2] = -np.inf  # a -inf neighbour stays -inf, never NaN
        cls = np.array([0, 1, 2, 3, 2])
        many = lik.interpolate_many(at, cls, poses)
        one = np.stack([lik.interpolate(a, cls, poses) for a in at])
        np.testing.assert_array_equal(many, one)
        assert not np.any(np.isnan(many))


@pytest.mark.parametrize("which", ["gaussian", "gaussian_diag", "gibbs"])
def test_log_likelihood_many_equals_log_likelihood_per_observation(model_1d, model_2d, which):
    for m, poses in ((model_1d, np.array([[0.0], [4.0], [123.4], [355.0], [719.0], [4.0]])),
                     (model_2d, np.array([[0.0, 10.0], [7.5, 33.0], [200.0, 80.0], [359.0, 12.0], [90.0, 45.0],
                                          [7.5, 33.0]]))):
        if which == "gaussian_diag":
            m = build_model(RENDER, NAMES, m.space, m.azimuths, m.elevations, n_components=10, n_noisy=12,
                            noise_sigma=0.02, max_shift=0, rng=0, progress=False, covariance="diag")
        if which == "gibbs":
            lik = GibbsLikelihood(m, mu=0.7)
        else:
            lik = GaussianLikelihood(m, temperature=1.5 if which == "gaussian_diag" else 1.0)
        cls = np.array([0, 1, 2, 3, 2, 0])
        obs = np.stack([lik.observe(RENDER(NAMES[i], p)) for i, p in ((1, [30.0] + [40.0] * (m.space.dims - 1)),
                                                                       (2, [200.0] + [60.0] * (m.space.dims - 1)))])
        many = lik.log_likelihood_many(obs, cls, poses)
        one = np.stack([lik.log_likelihood(o, cls, poses) for o in obs])
        assert many.shape == (2, 6)
        np.testing.assert_allclose(many, one, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("single_threaded", [True, False])
def test_batched_likelihood_same_with_one_product_or_per_row(model_1d, monkeypatch, single_threaded):
    """The batched path multiplies once when BLAS is single-threaded, row by row otherwise: same numbers."""
    from avr_nodes.core import likelihood as L

    assert isinstance(L.numpy_blas_single_threaded(), bool)  # the real probe answers without error
    monkeypatch.setattr(L, "numpy_blas_single_threaded", lambda: single_threaded)
    lik = GaussianLikelihood(model_1d)
    obs = _observations(lik, [3.0, 47.5, 200.0])
    cls, poses = np.array([0, 1, 2, 3]), np.array([[5.0], [95.0], [182.5], [359.5]])
    np.testing.assert_allclose(lik.log_likelihood_many(obs, cls, poses),
                               np.stack([lik.log_likelihood(o, cls, poses) for o in obs]), rtol=1e-9, atol=1e-9)
