"""Object model (2.2): build from a renderer, Eq. 6 statistics, versioned .npz with checksum checks."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.features import WaveletFeatures
from avr_nodes.core.model import (
    FORMAT_VERSION,
    ModelFileError,
    ModelMismatchError,
    ObjectModel,
    model_checksum,
    model_inputs,
)
from avr_nodes.core.model_build import ModelBuildSettings, build_inputs, build_model
from avr_nodes.core.types import PoseSpace
from support.synthetic_views import SyntheticRenderer

NAMES = ("cup", "duck", "mug")




@pytest.fixture(scope="module")
def model_1d():
    return build_model(SyntheticRenderer(NAMES), NAMES, PoseSpace(1), np.arange(0.0, 360.0, 10.0), n_components=6,
                       n_noisy=8, noise_sigma=0.01, max_shift=1, rng=1, checksum_settings={"size": 32}, progress=False)


def test_build_shapes_and_statistics(model_1d):
    m = model_1d
    assert m.view_shape == (36,) and m.features.shape == (3, 36, 6) and m.feature_shape == (6,)
    assert m.stat_mean.shape == (3, 36, 6) and m.stat_cov.shape == (3, 36, 6, 6) and m.covariance == "full"
    # the statistics' mean is near the clean feature; covariances are symmetric positive definite
    assert np.abs(m.stat_mean - m.features).max() < 0.5 * np.abs(m.features).max()
    assert np.allclose(m.stat_cov, np.swapaxes(m.stat_cov, -1, -2))
    assert np.all(np.linalg.eigvalsh(m.stat_cov) > 0)
    # the features are those of the rendered view
    img = SyntheticRenderer(NAMES)("duck", [120.0])
    assert m.extractor.extract(img) == pytest.approx(m.features[1, 12])
    assert m.view_poses()[12, 0] == 120.0


def test_same_seed_same_model(model_1d):
    again = build_model(SyntheticRenderer(NAMES), NAMES, PoseSpace(1), np.arange(0.0, 360.0, 10.0), n_components=6,
                        n_noisy=8, noise_sigma=0.01, max_shift=1, rng=1, checksum_settings={"size": 32}, progress=False)
    assert np.array_equal(again.stat_cov, model_1d.stat_cov)
    assert again.checksum == model_1d.checksum


def test_settings_object_builds_the_same_model_and_build_inputs_predicts_it(model_1d):
    settings = ModelBuildSettings(n_components=6, n_noisy=8, noise_sigma=0.01, max_shift=1,
                                  checksum_settings={"size": 32})
    again = build_model(SyntheticRenderer(NAMES), NAMES, PoseSpace(1), np.arange(0.0, 360.0, 10.0), settings=settings, rng=1,
                        progress=False)
    assert np.array_equal(again.stat_cov, model_1d.stat_cov) and again.checksum == model_1d.checksum
    assert build_inputs(NAMES, PoseSpace(1), np.arange(0.0, 360.0, 10.0), None, settings, seed=1) == model_1d.inputs
    with pytest.raises(TypeError, match="unknown model build setting.*n_component"):
        settings.with_changes(n_component=3)


def test_between_class_components_build_and_enter_the_inputs_only_when_used(tmp_path, model_1d):
    settings = ModelBuildSettings(n_components=6, n_noisy=8, noise_sigma=0.01, max_shift=1,
                                  checksum_settings={"size": 32}, between_class_components=2)
    m = build_model(SyntheticRenderer(NAMES), NAMES, PoseSpace(1), np.arange(0.0, 360.0, 10.0), settings=settings,
                    rng=1, progress=False)
    assert m.features.shape == (3, 36, 6) and m.extractor.between_class == 2
    assert m.inputs["extractor"]["between_class_components"] == 2 and m.checksum != model_1d.checksum
    assert "between_class_components" not in model_1d.inputs["extractor"]  # the paper's eigenspace: keys unchanged
    assert build_inputs(NAMES, PoseSpace(1), np.arange(0.0, 360.0, 10.0), None, settings, seed=1) == m.inputs
    path = m.save(tmp_path / "split.npz")
    again = ObjectModel.load(path, expected_inputs=m.inputs)
    assert again.extractor.between_class == 2
    img = SyntheticRenderer(NAMES)("duck", [120.0])
    assert again.extractor.extract(img) == pytest.approx(m.features[1, 12])
    with pytest.raises(ValueError, match=r"between_class_components must be 0 or in \[1, n_components - 1\]"):
        ModelBuildSettings(n_components=6, between_class_components=6)
    with pytest.raises(ValueError, match="needs the pca extractor"):
        ModelBuildSettings(extractor="wavelet", between_class_components=1)
    with pytest.raises(ValueError, match="pooling"):
        ModelBuildSettings(pooling=2.0)


def test_save_load_roundtrip_and_checks(model_1d, tmp_path):
    path = tmp_path / "m.npz"
    model_1d.save(path)
    with np.load(path, allow_pickle=False) as data:
        assert int(data["format_version"]) == FORMAT_VERSION
    loaded = ObjectModel.load(path, expected_checksum=model_1d.checksum)
    assert np.array_equal(loaded.features, model_1d.features)
    assert np.array_equal(loaded.stat_cov, model_1d.stat_cov)
    assert loaded.class_names == NAMES and loaded.space == PoseSpace(1)
    img = SyntheticRenderer(NAMES)("mug", [33.0])
    assert loaded.extractor.extract(img) == pytest.approx(model_1d.extractor.extract(img))
    # never overwrite silently
    before = path.read_bytes()
    with pytest.raises(FileExistsError, match="m.npz"):
        model_1d.save(path)
    assert path.read_bytes() == before
    model_1d.save(path, overwrite=True)
    # another object set / settings
    with pytest.raises(ModelMismatchError, match="m.npz"):
        ObjectModel.load(path, expected_checksum="0" * 64)
    other = dict(model_1d.inputs, class_names=["cup", "duck", "bunny"])
    with pytest.raises(ModelMismatchError, match="class_names"):
        ObjectModel.load(path, expected_inputs=other)
    assert ObjectModel.load(path, expected_inputs=model_1d.inputs).checksum == model_checksum(model_1d.inputs)


def test_file_errors(tmp_path, model_1d):
    with pytest.raises(ModelFileError, match="does not exist"):
        ObjectModel.load(tmp_path / "none.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip file")
    with pytest.raises(ModelFileError, match="corrupt"):
        ObjectModel.load(bad)
    old = tmp_path / "old.npz"
    np.savez(old, format_version=np.array(FORMAT_VERSION + 1), meta_json=np.array("{}"))
    with pytest.raises(ModelFileError, match="format_version"):
        ObjectModel.load(old)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, x=np.zeros(3))
    with pytest.raises(ModelFileError, match="format_version"):
        ObjectModel.load(foreign)
    with pytest.raises(ValueError, match=".npz"):
        model_1d.save(tmp_path / "m.pkl")


def test_model_2d_wavelet_diag():
    space = PoseSpace(2)
    m = build_model(SyntheticRenderer(NAMES), NAMES, space, np.arange(0.0, 360.0, 30.0), [15.0, 45.0, 75.0],
                    extractor=WaveletFeatures(), n_noisy=4, rng=0, progress=False, covariance="diag")
    assert m.view_shape == (12, 3) and m.features.shape == (3, 12, 3, 16, 2)
    assert m.covariance == "diag" and m.stat_cov.shape == (3, 12, 3, 32)
    assert m.view_poses()[2, 1].tolist() == [60.0, 45.0]
    with pytest.raises(ValueError, match="elevation"):
        build_model(SyntheticRenderer(NAMES), NAMES, space, [0.0, 90.0], progress=False)


def test_inputs_checksum_is_deterministic():
    a = model_inputs(NAMES, PoseSpace(1), [0, 10], None, {"type": "pca", "n_components": 3})
    b = model_inputs(list(NAMES), PoseSpace(1), np.array([0.0, 10.0]), None, {"type": "pca", "n_components": 3})
    assert model_checksum(a) == model_checksum(b)
    c = model_inputs(NAMES, PoseSpace(1), [0, 10], None, {"type": "pca", "n_components": 4})
    assert model_checksum(a) != model_checksum(c)


def test_noisy_copies_shift_like_shift_image():
    from avr_nodes.core.features import shift_image
    from avr_nodes.core.model_build import _noisy_copies

    rng = np.random.default_rng(4)
    grey = rng.uniform(size=(12, 10))
    copies = _noisy_copies(grey, 50, 0.0, 2, np.random.default_rng(9))
    shifts = np.random.default_rng(9).integers(-2, 3, (50, 2))
    for c, (dy, dx) in zip(copies, shifts):
        assert np.array_equal(c, shift_image(grey, int(dy), int(dx)))
    noisy = _noisy_copies(grey, 2000, 0.1, 0, np.random.default_rng(1))
    assert (noisy - grey).std() == pytest.approx(0.1, rel=0.02)
