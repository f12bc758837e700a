"""The scenario keys view_azimuth_sectors / view_elevation_band: parsed and validated, absent from every parameter
list and cache key at their defaults, part of the experience base's key when set, and reaching the environments."""
from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from avr_nodes.assembly import _key, simulator_settings
from avr_nodes.core.experience import config_differences
from avr_nodes.core.scenario import Scenario, parse_set_items
from avr_nodes.core.views import ViewLimits
from avr_nodes.nodes.components import episode_start


def cache_key(s: Scenario) -> str:
    """The experience base's cache key formula (``assembly.Pipeline.default_experience_path``)."""
    return _key({**s.experience_config("model"), "training_seeds": "per_episode"})


@pytest.mark.parametrize("name", ["cups", "figures", "clutter"])
def test_defaults_change_no_parameter_and_no_key(name):
    s = Scenario.load(name)
    assert s.view_azimuth_sectors == () and s.view_elevation_band == () and s.view_limits() is None
    params = s.to_params()
    assert "view_azimuth_sectors" not in params and "view_elevation_band" not in params
    assert "view_limits" not in s.experience_config("model")
    assert "view_azimuth_sectors" not in simulator_settings(s)
    same = s.replace(view_azimuth_sectors=[], view_elevation_band=[])
    assert same == s and cache_key(same) == cache_key(s)
    # an explicit full circle is every view too, but it is a stated setting (its parameters name it)
    assert s.replace(view_azimuth_sectors=[[0, 360]]).view_limits() is None


def test_set_keys_parse_to_limits_and_change_the_experience_key():
    cups = Scenario.load("cups")
    items = parse_set_items(["view_azimuth_sectors=[[0, 90]]"])
    s90 = cups.replace(**items)
    assert s90.view_azimuth_sectors == ((0.0, 90.0),) and s90.view_limits() == ViewLimits(((0.0, 90.0),))
    assert s90.to_params()["view_azimuth_sectors"] == ((0.0, 90.0),)
    s180 = cups.replace(view_azimuth_sectors=[[0, 180]])
    keys = {cache_key(cups), cache_key(s90), cache_key(s180)}
    assert len(keys) == 3  # a base trained on a restricted set is not the unrestricted one
    cfg = s90.experience_config("model")
    assert cfg["view_limits"] == {"azimuth_deg": [[0.0, 90.0]], "elevation_deg": None}
    # a base of one set is refused for another (and for none): the check sees the key on either side
    assert config_differences(cfg, cups.experience_config("model"))
    assert config_differences(cups.experience_config("model"), cfg)
    assert simulator_settings(s90)["view_azimuth_sectors"] == [0.0, 90.0]
    assert hash(s90) != hash(cups)  # hashable: the experiment's pipeline pool keys on the parameters


def test_a_file_with_the_keys_round_trips(tmp_path):
    s = Scenario.load("figures").replace(view_azimuth_sectors=[[300, 420]], view_elevation_band=[20, 50])
    path = s.save(tmp_path / "limited.yaml")
    text = yaml.safe_load(path.read_text())["/**"]["ros__parameters"]
    assert text["view_azimuth_sectors"] == [[300.0, 420.0]] and text["view_elevation_band"] == [20.0, 50.0]
    back = Scenario.load(path)
    assert back.view_limits() == ViewLimits(((300.0, 420.0),), (20.0, 50.0))
    assert json.dumps(back.to_params())  # JSON-able (summary.json)


def test_bad_values_name_the_key():
    cups = Scenario.load("cups")
    with pytest.raises(ValueError, match="scenario 'cups': view_azimuth_sectors"):
        cups.replace(view_azimuth_sectors=[[90, 0]])
    with pytest.raises(ValueError, match="view_azimuth_sectors"):
        cups.replace(view_azimuth_sectors=[0, 90])
    with pytest.raises(ValueError, match="view_elevation_band"):
        cups.replace(view_elevation_band=[60])
    with pytest.raises(ValueError, match="view_elevation_band"):
        Scenario.load("figures").replace(view_elevation_band=[82, 89])  # outside the band 10..80


def test_the_elevation_band_only_counts_in_2d_and_draws_start_poses_in_it():
    assert Scenario.load("cups").replace(view_elevation_band=[20, 40]).view_limits() is None
    fig = Scenario.load("figures").replace(view_elevation_band=[20, 40])
    lim = fig.view_limits()
    assert lim is not None
    for seed in range(20):
        _, pose = episode_start(fig.space, 4, seed, lim)
        assert 20.0 <= pose[1] <= 40.0
    _, plain = episode_start(fig.space, 4, 3)
    _, same = episode_start(fig.space, 4, 3, None)
    np.testing.assert_array_equal(plain, same)
