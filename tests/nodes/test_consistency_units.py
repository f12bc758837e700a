"""The pieces of the consistency check without a graph: the payloads, fingerprints and the comparison."""
from __future__ import annotations

import json

import pytest

from avr_interfaces import conversions as cv
from avr_nodes.nodes.common import ready_line
from avr_nodes.nodes.consistency import GraphCheck, differences, fingerprint, same
from support.nodes_harness import synthetic_components


def test_node_info_round_trip_and_validation():
    info = cv.NodeInfo("termination", "termination", "cups", "abc", {"t_max": 8}, {"policy": "rl"})
    back = cv.NodeInfo.from_msg(info.to_msg())
    assert (back.node, back.role, back.scenario, back.fingerprint, back.settings, back.parameters) == (
        "termination", "termination", "cups", "abc", {"t_max": 8}, {"policy": "rl"})
    with pytest.raises(cv.ConversionError, match="fingerprint"):
        cv.NodeInfo("n", "termination", "cups", "", {}).to_msg()
    with pytest.raises(cv.ConversionError, match="settings"):
        cv.NodeInfo.from_msg(cv.NodeInfo("n", "r", "", "f", {}).to_msg().__class__(
            data='{"node": "n", "role": "r", "fingerprint": "f", "settings": [1]}'))


def test_episode_start_carries_the_fingerprints_and_reads_an_older_one():
    h = cv.make_header(5)
    start = cv.EpisodeStart(0, 3, "recognize", h, "cups", {"termination": "abc"})
    back = cv.EpisodeStart.from_msg(start.to_msg())
    assert back.scenario == "cups" and back.fingerprints == {"termination": "abc"}
    old = cv.EpisodeStart(0, 3, "recognize", h).to_msg()
    assert set(json.loads(old.data)) == {"header", "episode", "seed", "mode"}  # the payload as before
    assert cv.EpisodeStart.from_msg(old).fingerprints == {}
    with pytest.raises(cv.ConversionError, match="fingerprints"):
        cv.EpisodeStart(0, 3, "recognize", h, "cups", {"termination": ""}).to_msg()


def test_fingerprints_follow_the_settings():
    a, b = synthetic_components(), synthetic_components(t_max=4)
    assert fingerprint(a.node_settings("termination")) == fingerprint(synthetic_components().node_settings("termination"))
    assert fingerprint(a.node_settings("termination")) != fingerprint(b.node_settings("termination"))
    assert a.node_settings("belief_fusion") == b.node_settings("belief_fusion")  # t_max is none of its settings
    with pytest.raises(ValueError, match="unknown node role 'planner'"):
        a.node_settings("planner")


def test_comparison_names_each_differing_setting():
    assert same([1.0], [1.0, 1.0]) and same(20, 20.0) and not same([2.0], [1.0]) and not same(True, 1)
    assert differences({"a": {"b": 1}, "c": 2}, {"a": {"b": 3}, "c": 2}) == ["a.b: ours 1 / theirs 3"]
    assert differences({"x": 1}, {}) == ['x: ours 1 / theirs "<not set>"']
    check = GraphCheck({"termination": {"t_max": 5}}, {"fixed_elevation_deg": 20.0, "seed": 0})
    check.add(cv.NodeInfo("simulator", "simulator", "", "f", {"fixed_elevation_deg": 30.0, "seed": 7, "extra": 1}))
    check.add(cv.NodeInfo("termination", "termination", "cups", fingerprint({"t_max": 5}), {"t_max": 5}))
    assert check.mismatches() == ["simulator: fixed_elevation_deg: ours 20.0 / theirs 30.0"]  # not seed
    assert check.silent() == [] and check.silent(["simulator"]) == ["termination"]
    line = ready_line(cv.NodeInfo("termination", "termination", "cups", "abc", {"t_max": 5}))
    assert line == "termination ready: scenario 'cups', fingerprint abc, settings {\"t_max\": 5}"
