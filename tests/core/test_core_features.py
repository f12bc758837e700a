"""Features: PCA eigenspace (Eq. 1-2) and Johnston-QMF local wavelet features (Eq. 3-4)."""
from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import pywt

from avr_nodes.core.features import (
    JOHNSTON_8TAP,
    PAPER_SHIFTS,
    PCAFeatures,
    WaveletFeatures,
    extractor_from_config,
    shift_image,
    to_grey,
)
from support.synthetic_views import clutter_scene


def test_to_grey():
    rgb = np.zeros((4, 5, 3), np.uint8)
    rgb[..., 1] = 255
    assert to_grey(rgb) == pytest.approx(np.full((4, 5), 0.587))
    assert to_grey(np.full((3, 3), 51, np.uint8)) == pytest.approx(np.full((3, 3), 0.2))
    with pytest.raises(ValueError, match="shape"):
        to_grey(np.zeros(5))


def test_pca_recovers_known_subspace():
    rng = np.random.default_rng(0)
    h = w = 16
    basis, _ = np.linalg.qr(rng.standard_normal((h * w, 3)))  # orthonormal columns
    mean = rng.uniform(0.3, 0.7, h * w)
    raw = rng.standard_normal((200, 3))
    q, _ = np.linalg.qr(raw - raw.mean(axis=0))  # centred, exactly uncorrelated columns
    coef = q * np.array([3.0, 2.0, 1.0])  # distinct variances: the principal axes are the basis vectors
    imgs = (mean + coef @ basis.T).reshape(200, h, w)
    pca = PCAFeatures().fit(imgs, 3)
    # the span of the components is the span of the basis
    proj_true = basis @ basis.T
    proj_fit = pca.components.T @ pca.components
    assert np.abs(proj_true - proj_fit).max() < 1e-8
    # the components are ordered by variance: the first one is the first basis direction (up to sign)
    assert abs(pca.components[0] @ basis[:, 0]) == pytest.approx(1.0, abs=1e-9)
    # Eq. 1 features reconstruct the images exactly and equal the centred coefficients up to rotation
    feats = pca.extract_many(imgs)
    assert feats.shape == (200, 3)
    assert np.abs(pca.reconstruct(feats[7]) - imgs[7]).max() < 1e-9
    assert pca.extract(imgs[7]) == pytest.approx(feats[7])
    assert np.var(feats, axis=0, ddof=1) == pytest.approx(pca.eigenvalues)
    # Eq. 2
    assert PCAFeatures.distance(feats[0], feats[:2]) == pytest.approx([0.0, np.linalg.norm(feats[0] - feats[1])])


def test_pca_save_roundtrip_and_errors():
    rng = np.random.default_rng(1)
    imgs = (rng.uniform(size=(20, 8, 8)) * 255).astype(np.uint8)
    pca = PCAFeatures().fit(imgs, 4)
    cfg = json.loads(json.dumps(pca.config()))
    again = extractor_from_config(cfg, pca.to_arrays())
    assert again.extract(imgs[3]) == pytest.approx(pca.extract(imgs[3]))
    with pytest.raises(ValueError, match="n_components"):
        PCAFeatures().fit(imgs, 50)
    with pytest.raises(ValueError, match="fitted to 8x8"):
        pca.extract(np.zeros((9, 9), np.uint8))
    with pytest.raises(RuntimeError, match="not fitted"):
        PCAFeatures().extract(imgs[0])


def test_wavelet_of_constant_image_is_analytic():
    wf = WaveletFeatures()
    img = np.full((64, 32), 100, np.uint8)
    f = wf.extract(img)
    assert f.shape == (8 * 4, 2)
    s = JOHNSTON_8TAP.sum()  # DC gain of one low-pass pass; 3 levels x 2 directions
    assert f[:, 0] == pytest.approx(np.full(32, np.log(100 / 255 * s ** 6)))
    # the QMF high-pass has zero DC gain: no detail, the floor epsilon instead of log(0)
    assert f[:, 1] == pytest.approx(np.full(32, np.log(wf.epsilon)))
    assert np.all(np.isfinite(wf.extract(np.zeros((16, 16), np.uint8))))


def test_wavelet_equals_pywt_wavedec2_per_block():
    wf = WaveletFeatures()
    rng = np.random.default_rng(2)
    grey = rng.uniform(size=(16, 24))
    coeffs = wf.coefficients(grey)
    assert coeffs.shape == (6, 4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for n, (i, j) in enumerate((i, j) for i in range(2) for j in range(3)):
            c = pywt.wavedec2(grey[8 * i:8 * i + 8, 8 * j:8 * j + 8], wf.wavelet, mode="periodization", level=3)
            assert coeffs[n, 0] == pytest.approx(c[0][0, 0])
            assert sorted(coeffs[n, 1:]) == pytest.approx(sorted(x[0, 0] for x in c[1]))
    g = wf.wavelet.dec_hi
    assert g == pytest.approx([(-1) ** n * JOHNSTON_8TAP[7 - n] for n in range(8)])


def test_wavelet_distance_and_shift_search():
    rng = np.random.default_rng(3)
    base = rng.uniform(size=(64, 64))
    base[20:44, 20:44] += 2.0
    model = WaveletFeatures().extract(base)
    moved = shift_image(base, 8, -8)
    plain = WaveletFeatures(distance_floor=1e-12, distance_cap=None)  # the paper's Eq. 4
    search = WaveletFeatures(shifts=PAPER_SHIFTS, distance_floor=1e-12, distance_cap=None)
    assert plain.distance(plain.observe(base), model[None])[0] == pytest.approx(1e-12)
    d_plain = plain.distance(plain.observe(moved), model[None])[0]
    d_search = search.distance(search.observe(moved), model[None])[0]
    # the search moves the observed image back by (-8, +8): interior blocks match, the best fit is far better
    assert d_search < 0.05 * d_plain
    # geometric mean: blocks distances 1 and 4 -> 2
    a = np.zeros((2, 2))
    b = np.array([[1.0, 0.0], [0.0, 4.0]])
    assert WaveletFeatures.block_distance(a, b) == pytest.approx(2.0)
    cfg = json.loads(json.dumps(search.config()))
    assert extractor_from_config(cfg, {}).shifts == PAPER_SHIFTS
    with pytest.raises(ValueError, match="power of two"):
        WaveletFeatures(block=6)


def test_wavelet_distance_floor_neutralises_exactly_matching_blocks():
    from avr_nodes.core.features import WaveletFeatures, extractor_from_config

    rng = np.random.default_rng(0)
    a = rng.normal(size=(16, 2))
    b = a.copy()
    b[:4] += 1.0  # 4 of 16 blocks differ by sqrt(2); the other 12 match exactly
    # the paper's floor 1e-12: the 12 exact matches drive the geometric mean to ~0
    assert WaveletFeatures.block_distance(a, b) < 1e-8
    wf = WaveletFeatures(distance_floor=0.05, distance_cap=None)
    assert wf.distance(a, b[None])[0] == pytest.approx(np.exp((12 * np.log(0.05) + 4 * np.log(np.sqrt(2))) / 16))
    assert wf.distance(a, a[None])[0] == pytest.approx(0.05)
    again = extractor_from_config(wf.config(), wf.to_arrays())
    assert again.distance_floor == 0.05 and not np.isfinite(again.distance_cap)
    # the paper's Eq. 4 keeps the config (and model checksums) it always had
    paper = WaveletFeatures(distance_floor=1e-12, distance_cap=None)
    assert "distance_floor" not in paper.config() and "distance_cap" not in paper.config()
    with pytest.raises(ValueError, match="distance_floor"):
        WaveletFeatures(distance_floor=0.0)
    with pytest.raises(ValueError, match="distance_cap"):
        WaveletFeatures(distance_floor=0.05, distance_cap=0.05)


def test_wavelet_defaults_clip_blocks_and_old_configs_load_as_built():
    from avr_nodes.core.features import WaveletFeatures, extractor_from_config

    wf = WaveletFeatures()
    assert (wf.distance_floor, wf.distance_cap) == (0.05, 0.5)
    cfg = json.loads(json.dumps(wf.config()))
    assert cfg["distance_floor"] == 0.05 and cfg["distance_cap"] == 0.5
    again = extractor_from_config(cfg, {})
    assert (again.distance_floor, again.distance_cap) == (0.05, 0.5)
    # a config saved before the floor/cap existed is Eq. 4 as the paper has it
    old = {k: v for k, v in cfg.items() if k not in ("distance_floor", "distance_cap")}
    legacy = extractor_from_config(old, {})
    assert legacy.distance_floor == 1e-12 and not np.isfinite(legacy.distance_cap)
    # every block counts between the floor and the cap: distances 0 / 0.3 / 9 -> 0.05 / 0.3 / 0.5
    a = np.zeros((3, 2))
    b = np.array([[0.0, 0.0], [0.3, 0.0], [0.0, 9.0]])
    assert wf.distance(a, b[None])[0] == pytest.approx((0.05 * 0.3 * 0.5) ** (1 / 3))
    # the chunked search equals the direct formula
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(5, 12, 2))
    models = rng.normal(size=(7, 3, 12, 2))
    direct = WaveletFeatures.block_distance(obs[None, None], models[:, :, None], 0.05, 0.5).min(axis=-1)
    assert wf.distance(obs, models) == pytest.approx(direct)
    with pytest.raises(ValueError, match="n_shifts"):
        wf.distance(obs[:, :5], models)


def test_cluttered_view_old_distances_pick_the_wrong_object_the_clipped_one_the_right():
    a, b, cluttered, _ = clutter_scene()
    for old in (WaveletFeatures(distance_floor=1e-12, distance_cap=None),
                WaveletFeatures(distance_floor=0.05, distance_cap=None)):
        d = old.distance(old.observe(cluttered), np.stack([old.extract(a), old.extract(b)]))
        assert d[1] < d[0]  # the clutter resembles B's panel more than A's plain background
    new = WaveletFeatures()
    d = new.distance(new.observe(cluttered), np.stack([new.extract(a), new.extract(b)]))
    assert d[0] < d[1]


def test_background_only_perturbation_changes_distances_by_a_bounded_factor():
    a, b, cluttered, clean = clutter_scene()
    centre = np.zeros(a.shape, bool)
    centre[24:40, 24:40] = True
    wf = WaveletFeatures()
    old = WaveletFeatures(distance_floor=0.05, distance_cap=None)
    models = {id(x): np.stack([x.extract(a), x.extract(b)]) for x in (wf, old)}
    for contrast in (1.0, 100.0):  # clutter of any contrast: only the background blocks change
        view = np.where(centre, clean, cluttered * contrast)
        changed = np.any(np.abs(wf.extract(clean) - wf.extract(view)) > 0, axis=1)
        k, n = int(changed.sum()), changed.size
        assert 0 < k < n
        bound = (wf.distance_cap / wf.distance_floor) ** (k / n)  # the most k of n clipped blocks can do
        ratio = wf.distance(wf.observe(view), models[id(wf)]) / wf.distance(wf.observe(clean), models[id(wf)])
        assert np.all(ratio <= bound * (1 + 1e-9)) and np.all(ratio >= 1 / bound / (1 + 1e-9))
        if contrast > 1:  # without the cap the clutter's contrast moves the distances without limit
            old_ratio = (old.distance(old.observe(view), models[id(old)])
                         / old.distance(old.observe(clean), models[id(old)]))
            assert np.max(old_ratio) > np.max(ratio)


def _pose_and_item_views() -> np.ndarray:
    """Two classes x 36 poses of 16 x 16: a bright bar that moves with the pose (large variance) and, in
    class 1 only, a faint 2 x 2 item in one corner."""
    h = w = 16
    views = np.full((2, 36, h, w), 0.3)
    for i in range(36):
        views[:, i, :, i % w] = 0.9  # the pose: a bright column that moves
        views[:, i, i % 5 + 4, :] += 0.3 * np.cos(np.radians(10 * i))
    views[1, :, 12:14, 12:14] += 0.05  # the item of class 1
    return views


def test_between_class_rows_see_a_small_item_that_the_leading_eigenvectors_miss():
    views = _pose_and_item_views()
    plain = PCAFeatures().fit(views.reshape(72, 16, 16), 3)
    split = PCAFeatures().fit_between_class(views, 3, 1)
    comps = split.components
    assert comps is not None and plain.components is not None
    assert comps @ comps.T == pytest.approx(np.eye(3), abs=1e-9)  # orthonormal rows
    assert comps[:2] == pytest.approx(plain.components[:2])  # the leading rows are Eq. 1's
    item = np.zeros((16, 16), bool)
    item[12:14, 12:14] = True
    assert np.sum(comps[2].reshape(16, 16)[item] ** 2) > 0.99  # the between-class row is the item
    gap_plain = np.linalg.norm(plain.extract_many(views[1]) - plain.extract_many(views[0]), axis=1)
    gap_split = np.linalg.norm(split.extract_many(views[1]) - split.extract_many(views[0]), axis=1)
    assert gap_split.min() > 0.09 and gap_plain.max() < 0.5 * gap_split.min()  # the item is 0.05 x 2 in norm
    assert split.eigenvalues is not None and np.all(split.eigenvalues >= 0)
    cfg = json.loads(json.dumps(split.config()))
    assert cfg["between_class_components"] == 1 and "between_class_components" not in plain.config()
    again = extractor_from_config(cfg, split.to_arrays())
    assert isinstance(again, PCAFeatures) and again.between_class == 1
    assert again.extract(views[1, 3]) == pytest.approx(split.extract(views[1, 3]))


def test_between_class_fit_names_what_is_wrong():
    views = _pose_and_item_views()
    with pytest.raises(ValueError, match=r"n_between must be in \[1, n_components - 1\] = \[1, 2\], got 3"):
        PCAFeatures().fit_between_class(views, 3, 3)
    with pytest.raises(ValueError, match=">= 2 classes"):
        PCAFeatures().fit_between_class(views[:1], 3, 1)
    with pytest.raises(ValueError, match=r"\(K classes, L poses, H, W\)"):
        PCAFeatures().fit_between_class(views[0], 3, 1)
