"""Eq. 6 view statistics that cover what an observation really differs by (pose off the grid, pixel
shifts): pose-jittered copies and pooled-covariance shrinkage (core.model.build_model), and the
properties that matter for recognition: the true class does not collapse to a wrong one on off-grid,
shifted views; a view without the distinguishing imprint leaves the classes near uniform."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.features import PCAFeatures
from avr_nodes.core.likelihood import GaussianLikelihood
from avr_nodes.core.model import STATISTICS_VERSION, model_checksum, model_inputs
from avr_nodes.core.model_build import build_model
from avr_nodes.core.types import PoseSpace

SIZE = 32
STEP = 10.0  # model grid step, degrees
GRID = np.arange(0.0, 360.0, STEP)


class ImprintCups:
    """Identical 'cups' (a bright band whose shading turns with azimuth) with a class-specific imprint.

    The imprint (a pair of dark Gaussian blobs whose spacing depends on the class) sits at azimuth 90
    and slides across the cup with the azimuth; it is visible for |azimuth - 90| < 80 (fading out), so
    views around 270 show no imprint and all classes look the same there. Everything moves smoothly and
    sub-pixel with the pose; ``shift`` moves the whole image by (sub-)pixels (camera/object placement).
    """

    def __init__(self, names: tuple[str, ...]) -> None:
        self.names = names
        self.y, self.x = np.mgrid[0:SIZE, 0:SIZE].astype(np.float64)

    def image(self, name: str, azimuth: float, shift: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
        k = self.names.index(name)
        y, x = self.y - shift[0], self.x - shift[1]
        body = 1.0 / (1.0 + np.exp(4.0 * (np.abs(x - 15.5) - 10))) / (1.0 + np.exp(4.0 * (np.abs(y - 15.5) - 12)))
        a = np.deg2rad(azimuth)
        shade = 0.55 + 0.05 * np.cos(a) * (x - 15.5) / 10.0 + 0.03 * np.sin(a) * (y - 15.5) / 12.0
        img = body * shade
        off = np.deg2rad((azimuth - 90.0 + 180.0) % 360.0 - 180.0)
        vis = np.clip((np.cos(off) - np.cos(np.deg2rad(80.0))) / (1 - np.cos(np.deg2rad(80.0))), 0.0, 1.0)
        if vis > 0:
            cx = 15.5 + 9.0 * np.sin(off)
            gap = 2.0 + 1.5 * k  # the classes differ in the spacing of the two blobs
            for cy in (15.5 - gap, 15.5 + gap):
                img = img - 0.35 * vis * body * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * 1.2**2))
        return np.clip(np.round(img * 255), 0, 255).astype(np.uint8)

    def __call__(self, name: str, pose: np.ndarray) -> np.ndarray:
        return self.image(name, float(np.asarray(pose).reshape(-1)[0]))


NAMES = ("narrow", "medium", "wide")
CUPS = ImprintCups(NAMES)


def _model(**kw):
    base = dict(n_components=8, n_noisy=24, noise_sigma=0.01, max_shift=1, rng=3, progress=False)
    base.update(kw)
    return build_model(CUPS, NAMES, PoseSpace(1), GRID, **base)


@pytest.fixture(scope="module")
def new_model():
    return _model()  # the defaults: common perturbations, pose_jitter 0.5, no pooling


OLD = dict(pose_jitter=0.0, pooling=0.0, common_perturbations=False)  # the estimate of statistics_version 1


@pytest.fixture(scope="module")
def old_model():
    return _model(**OLD)


def _posterior(lik: GaussianLikelihood, image: np.ndarray) -> np.ndarray:
    """Exact one-view class posterior (uniform prior over class x a dense pose grid)."""
    poses = np.arange(0.0, 360.0, 0.5)
    cls = np.repeat(np.arange(len(NAMES)), poses.size)
    ll = lik.log_likelihood(lik.observe(image), cls, np.tile(poses, len(NAMES))[:, None]).reshape(len(NAMES), -1)
    p = np.exp(ll - ll.max()).sum(axis=1)
    return p / p.sum()


def _perturbed_views(rng: np.random.Generator, n: int, centre: float, half_width: float):
    """Views at continuous poses (off the grid) shifted by up to 1.5 px per axis, continuously (the model
    saw grid poses and whole-pixel shifts only)."""
    for _ in range(n):
        k = int(rng.integers(len(NAMES)))
        az = centre + rng.uniform(-half_width, half_width)
        shift = (float(rng.uniform(-1.5, 1.5)), float(rng.uniform(-1.5, 1.5)))
        yield k, CUPS.image(NAMES[k], az, shift)


def _wrong_certain(lik: GaussianLikelihood, views) -> tuple[int, float, float]:
    """(views certain (> 0.99) of a wrong class, share with the true class on top, mean true-class mass)."""
    post = [(_posterior(lik, img), k) for k, img in views]
    wrong = sum(float(np.delete(p, k).max()) > 0.99 for p, k in post)
    return wrong, float(np.mean([p.argmax() == k for p, k in post])), float(np.mean([p[k] for p, k in post]))


def test_true_class_does_not_collapse_to_a_wrong_one_on_unseen_perturbations(new_model):
    views = list(_perturbed_views(np.random.default_rng(11), 40, 90.0, 50.0))  # the imprint is visible
    wrong, top, mass = _wrong_certain(GaussianLikelihood(new_model), views)
    assert wrong == 0 and top >= 0.9 and mass > 0.8
    # the perturbation is a real one: statistics from noise alone (no shifts, no pose jitter) collapse
    noise_only = _model(max_shift=0, **OLD)
    wrong, top, _ = _wrong_certain(GaussianLikelihood(noise_only), views)
    assert wrong >= 5 and top < 0.8


def test_a_view_without_the_imprint_leaves_the_classes_near_uniform(new_model, old_model):
    views = list(_perturbed_views(np.random.default_rng(5), 20, 270.0, 60.0))
    new = np.array([_posterior(GaussianLikelihood(new_model), img) for _, img in views])
    assert np.abs(new - 1.0 / 3.0).max() < 0.05
    # independent per-class estimates tell identical views apart by their sampling noise
    old = np.array([_posterior(GaussianLikelihood(old_model), img) for _, img in views])
    assert np.abs(old - 1.0 / 3.0).max() > 0.2


def test_identical_views_get_identical_statistics(new_model):
    """Common perturbations: where the classes look the same (azimuth 250..290), their statistics agree."""
    sel = (GRID >= 250) & (GRID <= 290)
    assert np.allclose(new_model.stat_mean[0, sel], new_model.stat_mean[1, sel])
    assert np.allclose(new_model.stat_cov[0, sel], new_model.stat_cov[2, sel])


def test_pose_jitter_spans_the_neighbouring_views():
    """No noise, no shifts, linear features: the jittered copies lie on the segment to the neighbours."""
    pca = PCAFeatures().fit(np.stack([CUPS(n, [a]) for n in NAMES for a in GRID]), 8)
    m = build_model(CUPS, NAMES, PoseSpace(1), GRID, extractor=pca, n_noisy=400, noise_sigma=0.0, max_shift=0,
                    pose_jitter=0.5, pooling=0.0, regularisation=0.0, rng=0, progress=False)
    f = m.features.reshape(len(NAMES), GRID.size, -1)
    for c, v in ((0, 9), (1, 3), (2, 30)):
        nxt, prv = f[c, (v + 1) % GRID.size] - f[c, v], f[c, v - 1] - f[c, v]
        cov = m.stat_cov[c, v]
        # t ~ U(-0.5, 0.5) steps toward the neighbour: E|t|^2 = 1/12, half each side
        expected = (np.outer(nxt, nxt) + np.outer(prv, prv)) / 24.0
        expected -= np.outer(nxt + prv, nxt + prv) / 64.0  # minus the mean's outer product (E|t| = 1/4)
        assert np.allclose(cov, expected, atol=0.15 * np.abs(expected).max())
        assert np.allclose(m.stat_mean[c, v], f[c, v] + (nxt + prv) / 8.0, atol=0.1 * np.abs(nxt).max())


def test_pooling_shrinks_towards_the_pooled_covariance():
    plain = _model(pooling=0.0, regularisation=0.0)
    pooled = _model(pooling=0.3, regularisation=0.0)
    cov = plain.stat_cov.reshape(-1, *plain.stat_cov.shape[-2:])
    want = 0.7 * cov + 0.3 * cov.mean(axis=0)
    assert np.allclose(pooled.stat_cov.reshape(want.shape), want, atol=1e-8)
    assert np.allclose(pooled.stat_mean, plain.stat_mean)
    one = _model(pooling=1.0).stat_cov.reshape(want.shape)
    assert np.allclose(one, one[0])


def test_2d_jitter_keeps_covariances_positive_definite():
    class Tilted(ImprintCups):
        def __call__(self, name, pose):
            pose = np.asarray(pose).reshape(-1)
            img = self.image(name, float(pose[0])).astype(float)
            return np.clip(img * (0.8 + 0.4 * (pose[1] - 10.0) / 70.0), 0, 255).astype(np.uint8)

    m = build_model(Tilted(NAMES), NAMES, PoseSpace(2), np.arange(0.0, 360.0, 30.0), [10.0, 45.0, 80.0],
                    n_components=6, n_noisy=12, rng=0, progress=False)
    eig = np.linalg.eigvalsh(m.stat_cov.reshape(-1, 6, 6))
    assert np.all(eig > 0)
    assert np.all(np.isfinite(GaussianLikelihood(m).log_likelihood_at_views(m.features[0, 2, 1])))


def test_statistics_settings_enter_the_checksum_and_are_checked():
    a, b = _model(), _model(pose_jitter=0.25)
    assert a.checksum != b.checksum
    assert a.inputs["statistics"]["statistics_version"] == STATISTICS_VERSION
    assert a.inputs["statistics"]["pose_jitter"] == 0.5 and b.inputs["statistics"]["pose_jitter"] == 0.25
    # model_inputs' defaults are build_model's: a default build is found by its default inputs
    spec = {"type": "pca", "n_components": 8}
    assert model_checksum(model_inputs(NAMES, PoseSpace(1), GRID, None, spec, 24, 0.01, 1, 3)) == a.checksum
    # a model without statistics keeps the checksum it always had (no statistics entry)
    assert "statistics" not in model_inputs(NAMES, PoseSpace(1), GRID, None, spec)
    for bad in (dict(pose_jitter=-0.1), dict(pose_jitter=1.5), dict(pooling=2.0), dict(pooling=float("nan"))):
        with pytest.raises(ValueError, match="pose_jitter|pooling"):
            _model(**bad)


def test_gibbs_mu_calibration_maximises_the_true_class_log_posterior():
    from avr_nodes.core.likelihood import GibbsLikelihood, estimate_gibbs_mu

    m = build_model(CUPS, NAMES, PoseSpace(1), GRID, n_components=8, rng=0, progress=False)
    rng = np.random.default_rng(2)
    cls = np.arange(30) % len(NAMES)
    poses = rng.uniform(0.0, 360.0, (30, 1))
    imgs = [np.clip(CUPS(NAMES[c], p).astype(float) + rng.normal(0, 4, (SIZE, SIZE)), 0, 255).astype(np.uint8)
            for c, p in zip(cls, poses, strict=True)]
    mu = estimate_gibbs_mu(m, imgs, cls)

    def score(mu_: float) -> float:
        lik = GibbsLikelihood(m, mu_)
        out = []
        for img, c in zip(imgs, cls, strict=True):
            ll = lik.log_likelihood_at_views(lik.observe(img))
            per_class = np.log(np.exp(ll - ll.max()).sum(axis=1))
            out.append(per_class[c] - np.log(np.exp(per_class - per_class.max()).sum()) - per_class.max())
        return float(np.mean(out))

    assert score(mu) >= max(score(mu / 3), score(3 * mu)) - 1e-9
    # "ml": the mean (interpolated) distance at the true class and pose
    lik = GibbsLikelihood(m, 1.0)
    d = [-lik.log_likelihood(lik.observe(img), np.array([c]), p[None])[0] for img, c, p in zip(imgs, cls, poses,
                                                                                                strict=True)]
    assert estimate_gibbs_mu(m, imgs, cls, poses, method="ml") == pytest.approx(np.mean(d))
    with pytest.raises(ValueError, match="poses"):
        estimate_gibbs_mu(m, imgs, cls, method="ml")
    with pytest.raises(ValueError, match="method"):
        estimate_gibbs_mu(m, imgs, cls, method="mean")
    with pytest.raises(ValueError, match="classes"):
        estimate_gibbs_mu(m, imgs, cls + 5)


def test_loading_a_model_with_old_statistics_warns(tmp_path, caplog):
    from avr_nodes.core.model import ObjectModel

    m = _model(n_noisy=4)
    m.inputs = {k: v for k, v in m.inputs.items() if k != "statistics"}  # as pre-version-2 code wrote it
    path = m.save(tmp_path / "old.npz")
    with caplog.at_level("WARNING", logger="avr_nodes.core.model"):
        ObjectModel.load(path)
    assert "rebuild" in caplog.text
    caplog.clear()
    current = _model(n_noisy=4).save(tmp_path / "new.npz")
    with caplog.at_level("WARNING", logger="avr_nodes.core.model"):
        ObjectModel.load(current)
    assert "statistics of version" not in caplog.text


def test_common_perturbed_copies_shift_like_shift_image_for_every_class():
    from avr_nodes.core.features import shift_image
    from avr_nodes.core.model_build import _grid_neighbours, _perturbed_copies

    rng = np.random.default_rng(4)
    grey = rng.uniform(size=(3, 5, 12, 10))  # K=3 classes, L=5 views
    copies = _perturbed_copies(grey, 2, 9, 0.0, 2, 0.0, _grid_neighbours((5,)), np.random.default_rng(8))
    again = np.random.default_rng(8)
    again.random((9, 2))  # the pose-jitter draws come first
    shifts = again.integers(-2, 3, (9, 2))
    assert copies.shape == (3, 9, 12, 10)
    for c in range(3):
        for i, (dy, dx) in enumerate(shifts):
            assert np.array_equal(copies[c, i], shift_image(grey[c, 2], int(dy), int(dx)))
