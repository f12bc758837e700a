"""The feature extractor's arrays of a model file are checked on load (issue 32, item 10).

A valid archive whose eigenspace arrays (``x_pca_mean``, ``x_pca_components``, ``x_pca_eigenvalues``) hold NaN
or inf, are not orthonormal, or have shapes that do not fit the config, each other or the features, is refused
with a ``ModelFileError`` naming the file and the array; recognition never decides on NaN likelihoods. A model
fitted with between-class rows (orthonormal to round-off) still loads.
"""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.model import ModelFileError, ObjectModel
from avr_nodes.core.model_build import build_model
from avr_nodes.core.types import PoseSpace
from support.synthetic_views import SyntheticRenderer

NAMES = ("cup", "duck", "mug")


def _model(**kw) -> ObjectModel:
    return build_model(SyntheticRenderer(NAMES), NAMES, PoseSpace(1), np.arange(0.0, 360.0, 30.0), n_components=4,
                       rng=1, progress=False, **kw)


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "model.npz"
    _model().save(path)
    return path


def _tampered(src, dst, key, change):
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: np.array(z[k]) for k in z.files}
    arrays[key] = change(arrays[key].astype(np.float64))
    np.savez(dst, **arrays)
    return dst


def _set(index, value):
    def change(a):
        a[index] = value
        return a
    return change


def _rotated_and_stretched(a):
    a = a.copy()
    a[1] = 0.8 * a[1] + 0.6 * a[0] + 0.3 * a[2]  # no longer unit length, nor orthogonal to rows 0 and 2
    return a


@pytest.mark.parametrize("key, change, words", [
    ("x_pca_components", _set((1, 5), np.nan), "array 'x_pca_components' holds a non-finite value (nan at index (1, 5))"),
    ("x_pca_components", _set((0, 0), np.inf), "array 'x_pca_components' holds a non-finite value (inf"),
    ("x_pca_mean", _set((3, 3), np.nan), "array 'x_pca_mean' holds a non-finite value"),
    ("x_pca_eigenvalues", _set(2, -np.inf), "array 'x_pca_eigenvalues' holds a non-finite value"),
    ("x_pca_components", _rotated_and_stretched, "array 'x_pca_components' is not orthonormal"),
    ("x_pca_components", lambda a: 1.0001 * a, "array 'x_pca_components' is not orthonormal"),
    ("x_pca_components", lambda a: a[:3], "array 'x_pca_components' has shape (3, 1024), expected (4, 1024)"),
    ("x_pca_components", lambda a: a[:, :200], "array 'x_pca_components' has shape (4, 200), expected (4, 1024)"),
    ("x_pca_mean", lambda a: a[:8], "array 'x_pca_mean' has shape (8, 32), the model's config records images of [32, 32]"),
    ("x_pca_eigenvalues", lambda a: a[:2], "array 'x_pca_eigenvalues' has shape (2,), expected (4,)"),
    ("x_pca_eigenvalues", _set(0, -1.0), "array 'x_pca_eigenvalues' holds a negative variance"),
])
def test_damaged_eigenspace_arrays_are_refused_naming_file_and_array(model_file, tmp_path, key, change, words):
    bad = _tampered(model_file, tmp_path / "damaged.npz", key, change)
    with pytest.raises(ModelFileError) as refused:
        ObjectModel.load(bad)
    text = str(refused.value)
    assert str(bad) in text and words in text, text
    assert "delete it and rebuild the model" in text


def test_a_missing_eigenspace_array_is_named(model_file, tmp_path):
    with np.load(model_file, allow_pickle=False) as z:
        arrays = {k: np.array(z[k]) for k in z.files if k != "x_pca_eigenvalues"}
    np.savez(tmp_path / "short.npz", **arrays)
    with pytest.raises(ModelFileError, match=r"array 'x_pca_eigenvalues' is missing"):
        ObjectModel.load(tmp_path / "short.npz")


def test_features_of_another_length_than_the_eigenspace_are_refused(model_file, tmp_path):
    bad = _tampered(model_file, tmp_path / "long.npz", "features", lambda a: np.concatenate([a, a[..., :1]], axis=-1))
    with pytest.raises(ModelFileError, match=r"array 'features' holds vectors of shape \(5,\), the eigenspace has 4"):
        ObjectModel.load(bad)


def test_good_eigenspaces_load(model_file, tmp_path):
    model = ObjectModel.load(model_file)
    assert np.all(np.isfinite(model.extractor.components))
    between = _model(between_class_components=2)  # rows made orthogonal to the leading ones after the fit
    between.save(tmp_path / "between.npz")
    assert ObjectModel.load(tmp_path / "between.npz").extractor.between_class == 2
