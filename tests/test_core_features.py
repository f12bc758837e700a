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
    plain = WaveletFeatures()
    search = WaveletFeatures(shifts=PAPER_SHIFTS)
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
    # default floor 1e-12: the 12 exact matches drive the geometric mean to ~0
    assert WaveletFeatures.block_distance(a, b) < 1e-8
    wf = WaveletFeatures(distance_floor=0.05)
    assert wf.distance(a, b[None])[0] == pytest.approx(np.exp((12 * np.log(0.05) + 4 * np.log(np.sqrt(2))) / 16))
    assert wf.distance(a, a[None])[0] == pytest.approx(0.05)
    again = extractor_from_config(wf.config(), wf.to_arrays())
    assert again.distance_floor == 0.05
    assert "distance_floor" not in WaveletFeatures().config()  # old configs and checksums unchanged
    with pytest.raises(ValueError, match="distance_floor"):
        WaveletFeatures(distance_floor=0.0)
