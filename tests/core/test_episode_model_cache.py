"""The model cache is keyed by everything the model depends on, code versions included."""
from __future__ import annotations

import pytest

from avr_nodes.assembly import Pipeline
from avr_nodes.core import model as model_mod
from avr_nodes.core.model import ModelMismatchError
from avr_nodes.core.scenario import Scenario

TINY = dict(model_azimuth_step_deg=30.0, n_noisy=4, n_components=3, image_width=32, image_height=32)


def test_a_new_statistics_version_gets_a_new_cache_file(tmp_path, monkeypatch):
    pipe = Pipeline(Scenario.load("cups").replace(**TINY), cache_dir=tmp_path, progress=False)
    try:
        before = pipe.model_path()
        monkeypatch.setattr(model_mod, "STATISTICS_VERSION", model_mod.STATISTICS_VERSION + 1)
        assert pipe.model_path() != before
        assert pipe.model_path().parent == before.parent
    finally:
        pipe.close()


def test_a_cached_file_that_does_not_match_is_refused_not_used(tmp_path, monkeypatch):
    scenario = Scenario.load("cups").replace(**TINY)
    built = Pipeline(scenario, cache_dir=tmp_path, progress=False)
    try:
        path = built.model_path()
        built.model()
    finally:
        built.close()
    # Same cache file name, but the code would now build something else (e.g. a new statistics estimate
    # whose version was not bumped in the key): the file is refused with the differing entry named.
    monkeypatch.setattr(Pipeline, "model_path", lambda self: path)
    monkeypatch.setattr(model_mod, "STATISTICS_VERSION", model_mod.STATISTICS_VERSION + 1)
    again = Pipeline(scenario, cache_dir=tmp_path, progress=False)
    try:
        with pytest.raises(ModelMismatchError, match="statistics"):
            again.model()
    finally:
        again.close()
    assert path.is_file()


def test_store_experience_writes_where_the_scenario_loads_and_refuses_another_scenarios_base(tmp_path):
    pytest.importorskip("pybullet")
    scenario = Scenario.load("cups").replace(**TINY, n_train_episodes=1, t_max=3)
    pipe = Pipeline(scenario, cache_dir=tmp_path, progress=False)
    try:
        base = pipe.experience()
        other = Pipeline(scenario.replace(gamma=0.5), cache_dir=tmp_path, progress=False)
        with pytest.raises(ValueError, match="gamma"):
            other.store_experience(base)  # a gamma-0 base is not the gamma-0.5 scenario's
        assert not other.experience_path().exists()
        base.q[:] = 123.0  # a base "trained elsewhere": stored, then loaded by the next experience()
        base.config["trained_by"] = "test"
        assert pipe.store_experience(base, overwrite=True) == pipe.experience_path()  # issue 16: only with overwrite
        loaded = pipe.experience()
        assert loaded is not base and float(loaded.q[0]) == 123.0 and loaded.config["trained_by"] == "test"
    finally:
        pipe.close()


def test_a_float_parameter_given_as_an_int_gives_the_same_cache_key(tmp_path):
    base = Scenario.load("cups").replace(**TINY)
    as_int = base.replace(model_azimuth_step_deg=30, gamma=0, kernel_width_d=3)  # e.g. --set key=30
    assert isinstance(as_int.model_azimuth_step_deg, float) and isinstance(as_int.kernel_width_d, float)
    assert as_int == base.replace(kernel_width_d=3.0)
    a = Pipeline(base, cache_dir=tmp_path, progress=False)
    b = Pipeline(as_int, cache_dir=tmp_path, progress=False)
    try:
        assert a.model_path() == b.model_path()
    finally:
        a.close()
        b.close()
