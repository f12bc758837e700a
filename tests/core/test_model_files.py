"""Model files checked on load for finite, sane content, and written atomically (issue 20, case 6).

A valid archive whose numbers are damaged (NaN covariances, a class's statistics copied from another, a
covariance that is not positive definite, arrays of other shapes than the recorded settings) is refused
with a ModelFileError naming the file, the array and what to do; a full disk or a read-only place while
the model is written gives a FileWriteError, and no ``.tmp.npz`` is left behind.
"""
from __future__ import annotations

import errno
import os

import numpy as np
import pytest

from avr_nodes.core.files import FileWriteError
from avr_nodes.core.model import ModelFileError, ObjectModel
from avr_nodes.core.model_build import build_model
from avr_nodes.core.types import PoseSpace
from support.synthetic_views import SyntheticRenderer

NAMES = ("cup", "duck", "mug")


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    model = build_model(SyntheticRenderer(NAMES), NAMES, PoseSpace(1), np.arange(0.0, 360.0, 30.0), n_components=4,
                        n_noisy=6, noise_sigma=0.01, max_shift=1, rng=1, progress=False, covariance="full")
    path = tmp_path_factory.mktemp("model") / "model.npz"
    model.save(path)
    return path


def _tampered(src, dst, **changes):
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: np.array(z[k]) for k in z.files}
    for key, change in changes.items():
        arrays[key] = change(arrays[key])
    np.savez(dst, **arrays)
    return dst


def test_a_good_model_file_loads(model_file):
    model = ObjectModel.load(model_file)
    assert model.covariance == "full" and model.has_statistics


def _nan_at(a, index):
    a = a.astype(np.float64)
    a[index] = np.nan
    return a


@pytest.mark.parametrize("key, change, words", [
    ("stat_cov", lambda a: _nan_at(a, (1, 2, 0, 0)), "'stat_cov' holds a non-finite value"),
    ("stat_cov", lambda a: np.where(np.isfinite(a), np.inf, a), "'stat_cov' holds a non-finite value"),
    ("stat_mean", lambda a: _nan_at(a, (0, 0, 1)), "'stat_mean' holds a non-finite value"),
    ("features", lambda a: _nan_at(a, (2, 3, 0)), "'features' holds a non-finite value"),
    ("stat_cov", lambda a: -a, "not positive definite"),
    ("stat_cov", lambda a: np.concatenate([a[:1], a[:1], a[2:]]), "'stat_cov' of class 'duck' is identical to "
                                                                  "class 'cup'"),
    ("stat_mean", lambda a: np.concatenate([a[:2], a[1:2]]), "'stat_mean' of class 'mug' is identical to class "
                                                             "'duck'"),
    ("stat_cov", lambda a: a[:, :-1], "'stat_cov' has shape"),
    ("features", lambda a: a[:, :-1], "features must start with shape"),
])
def test_a_model_of_damaged_numbers_is_refused_naming_file_and_array(model_file, tmp_path, key, change, words):
    bad = _tampered(model_file, tmp_path / "bad.npz", **{key: change})
    with pytest.raises(ModelFileError) as err:
        ObjectModel.load(bad)
    text = str(err.value)
    assert words in text and str(bad) in text and ("rebuild" in text)


def test_a_pose_grid_other_than_the_recorded_settings_is_refused(model_file, tmp_path):
    cut = {key: (lambda a: a[:-1]) if key == "azimuths" else (lambda a: a[:, :-1])
           for key in ("azimuths", "features", "stat_mean", "stat_cov")}
    with pytest.raises(ModelFileError, match="array 'azimuths' has 11 views, the recorded settings have 12"):
        ObjectModel.load(_tampered(model_file, tmp_path / "bad.npz", **cut))


def test_an_asymmetric_covariance_is_refused(model_file, tmp_path):
    def skew(a):
        a = a.copy()
        a[0, 0, 0, 1] += 1.0
        return a
    with pytest.raises(ModelFileError, match="'stat_cov' holds a covariance that is not symmetric"):
        ObjectModel.load(_tampered(model_file, tmp_path / "bad.npz", stat_cov=skew))


@pytest.mark.parametrize("code, words", [(errno.ENOSPC, "disk is full"), (errno.EROFS, "not writable")])
def test_a_full_disk_while_the_model_is_written_leaves_no_temporary_file(model_file, tmp_path, monkeypatch, code,
                                                                          words):
    model = ObjectModel.load(model_file)

    def full(path, **arrays):
        with open(path, "wb") as fh:
            fh.write(b"partial")
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(np, "savez", full)
    target = tmp_path / "cache" / "model.npz"
    with pytest.raises(FileWriteError, match=f"cannot write the object model {target}.*{words}"):
        model.save(target)
    assert os.listdir(target.parent) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_a_read_only_cache_while_the_model_is_written_is_named(model_file, tmp_path):
    model = ObjectModel.load(model_file)
    cache = tmp_path / "ro"
    cache.mkdir()
    cache.chmod(0o555)
    try:
        with pytest.raises(FileWriteError, match="not writable"):
            model.save(cache / "model.npz")
        assert os.listdir(cache) == []
    finally:
        cache.chmod(0o755)
