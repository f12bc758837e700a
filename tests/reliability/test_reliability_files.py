"""Reliability: missing, corrupt and mismatched model and experience files (tmp cache directories).

A file the code cannot use gets a clear error naming the file and what to do; the user's file is never
rebuilt or retrained over silently (its bytes stay as they were).
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from avr_nodes.assembly import Pipeline
from avr_nodes.core.model import ModelFileError, ModelMismatchError, ObjectModel
from avr_nodes.core.scenario import Scenario

pytestmark = pytest.mark.sim

TINY = dict(image_width=16, image_height=16, model_azimuth_step_deg=30.0, n_components=4, likelihood="gibbs",
            gibbs_mu=1.0, n_noisy=0, n_particles=120, n_train_episodes=1, t_max=3)


def tiny(name: str = "tiny", base: str = "cups", **overrides) -> Scenario:
    return Scenario.load(base).replace(name=name, **{**TINY, **overrides})


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A tiny cups model and experience base in a cache directory of their own (built once)."""
    pytest.importorskip("pybullet")
    cache = tmp_path_factory.mktemp("cache")
    pipe = Pipeline(tiny(), cache_dir=cache, progress=False)
    pipe.model()
    pipe.experience()
    yield pipe
    pipe.close()


def _copy_cache(built, tmp_path: Path) -> Pipeline:
    """A fresh pipeline on a copy of the built cache (tests damage their own copy)."""
    import shutil

    shutil.copytree(built.cache_dir, tmp_path / "cache")
    return Pipeline(built.scenario, cache_dir=tmp_path / "cache", progress=False)


# --------------------------------------------------------------------------------------------- models
def test_a_missing_model_file_is_named(tmp_path):
    with pytest.raises(ModelFileError, match=r"model file .*nothing\.npz does not exist; build it first"):
        ObjectModel.load(tmp_path / "nothing.npz")


@pytest.mark.parametrize("damage", ["garbage", "truncated", "empty", "no_version"])
def test_a_corrupt_model_in_the_cache_is_refused_not_rebuilt(built, tmp_path, damage):
    pipe = _copy_cache(built, tmp_path)
    path = pipe.model_path()
    raw = path.read_bytes()
    if damage == "garbage":
        path.write_bytes(b"this is not a zip archive" * 20)
    elif damage == "truncated":
        path.write_bytes(raw[: len(raw) // 2])
    elif damage == "empty":
        path.write_bytes(b"")
    else:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files if k != "format_version"}
        with path.open("wb") as f:
            np.savez(f, **arrays)
    before = digest(path)
    with pytest.raises(ModelFileError) as e:
        pipe.model()
    assert str(path) in str(e.value)
    if damage == "no_version":
        assert "no format_version entry: not an avr object model" in str(e.value)
    else:
        assert "corrupt" in str(e.value) and "rebuild" in str(e.value)
    assert digest(path) == before  # not rebuilt over


def test_a_model_of_another_format_version_is_refused(built, tmp_path):
    path = tmp_path / "old.npz"
    with np.load(built.model_path(), allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["format_version"] = np.array(99)
    np.savez(path, **arrays)
    with pytest.raises(ModelFileError, match=r"format_version 99, this code reads 1; rebuild"):
        ObjectModel.load(path)


def test_a_model_built_for_other_settings_is_refused_by_checksum(built, tmp_path):
    other = Pipeline(tiny(name="tiny_other", n_components=3), cache_dir=tmp_path, progress=False)
    try:
        other_path = other.model_path()
        assert other_path != built.model_path()  # other settings: another cache file, never the same one
        with pytest.raises(ModelMismatchError, match=r"built for another object set or other settings; rebuild"):
            ObjectModel.load(built.model_path(), expected_checksum="0" * 64)
    finally:
        other.close()
    before = digest(built.model_path())
    again = Pipeline(built.scenario, cache_dir=built.cache_dir, progress=False)
    try:
        assert again.model().checksum == built.model().checksum  # the cached file, loaded as it is
    finally:
        again.close()
    assert digest(built.model_path()) == before


def test_an_explicit_model_file_of_another_object_set_is_refused(built, tmp_path):
    from avr_nodes.core.model_build import build_model
    from support.nodes_harness import CLASSES, SPACE, render

    other = build_model(render, CLASSES, SPACE, np.arange(0.0, 360.0, 30.0), extractor="pca", n_components=4,
                        progress=False).save(tmp_path / "stripes.npz")
    wrong = Pipeline(built.scenario, cache_dir=tmp_path / "c2", progress=False, model_file=other)
    try:
        with pytest.raises(ModelMismatchError):
            wrong.model()
    finally:
        wrong.close()


# --------------------------------------------------------------------------------------------- experience bases
def _rewrite(path: Path, **entries) -> None:
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(entries)
    with path.open("wb") as f:
        np.savez(f, **arrays)


def test_an_experience_base_of_another_version_is_refused_not_retrained(built, tmp_path):
    pipe = _copy_cache(built, tmp_path)
    path = pipe.experience_path()
    _rewrite(path, format_version=np.array(0))
    before = digest(path)
    with pytest.raises(ValueError, match=r"format_version 0 is not supported \(expected 1\); retrain it") as e:
        pipe.experience()
    assert str(path) in str(e.value)
    assert digest(path) == before


def test_an_experience_base_of_another_configuration_is_refused(built, tmp_path):
    pipe = _copy_cache(built, tmp_path)
    path = pipe.experience_path()
    config = json.loads(str(np.load(path, allow_pickle=False)["config"]))
    config["reward"] = "class_certainty"
    _rewrite(path, config=np.array(json.dumps(config, sort_keys=True)))
    before = digest(path)
    with pytest.raises(ValueError, match=r"does not match the requested configuration \(reward: file has "
                                         r"'class_certainty', expected 'entropy'\)"):
        pipe.experience()
    assert digest(path) == before


def test_an_explicit_experience_file_of_other_settings_is_refused_not_overwritten(built, tmp_path):
    user_file = tmp_path / "mine.npz"
    user_file.write_bytes(built.experience_path().read_bytes())
    before = digest(user_file)
    other = Pipeline(tiny(t_max=5), cache_dir=built.cache_dir, progress=False, experience_file=user_file)
    try:
        with pytest.raises(ValueError, match=r"t_max: file has 3, expected 5"):
            other.experience()
    finally:
        other.close()
    assert digest(user_file) == before


def test_a_truncated_experience_base_is_refused_naming_the_file(built, tmp_path):
    pipe = _copy_cache(built, tmp_path)
    path = pipe.experience_path()
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])
    before = digest(path)
    with pytest.raises(ValueError, match="experience base") as e:
        pipe.experience()
    assert str(path) in str(e.value)
    assert digest(path) == before


def test_a_garbage_experience_base_is_refused_naming_the_file(built, tmp_path):
    pipe = _copy_cache(built, tmp_path)
    path = pipe.experience_path()
    path.write_bytes(b"\x93NUMPY garbage" * 10)
    before = digest(path)
    with pytest.raises(ValueError, match="not a readable experience base") as e:
        pipe.experience()
    assert str(path) in str(e.value)
    assert digest(path) == before


@pytest.mark.ros
def test_a_missing_experience_file_is_named_by_the_policy_node(ros_context, tmp_path):
    from avr_nodes.nodes.viewpoint_policy import ViewpointPolicyNode
    from support.nodes_harness import synthetic_components

    parts = synthetic_components(experience_path=tmp_path / "absent.npz")
    with pytest.raises(ValueError, match=r"needs an experience base: none at .*absent\.npz"):
        ViewpointPolicyNode(parts, context=ros_context)


def test_the_installed_policy_node_exits_cleanly_on_a_truncated_experience_base(built, tmp_path):
    """Whatever the loader raises, a stand-alone node exits with one line naming the problem, no traceback."""
    import subprocess

    from support.ros import installed

    pipe = _copy_cache(built, tmp_path)
    path = pipe.experience_path()
    path.write_bytes(path.read_bytes()[:200])
    scenario_file = built.scenario.save(tmp_path / f"{built.scenario.name}.yaml")  # same name: the same cache keys
    env, exe = installed("avr_nodes", "viewpoint_policy", AVR_CACHE_DIR=str(pipe.cache_dir))
    out = subprocess.run([str(exe), "--ros-args", "-p", f"scenario:={scenario_file}"], env=env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode != 0
    assert "ViewpointPolicyNode: cannot start:" in out.stderr, out.stderr
    assert "Traceback" not in out.stderr, out.stderr
    assert len(path.read_bytes()) == 200  # not retrained over
