"""Reliability: bad parameters. A node refuses to start with a message naming the parameter and its allowed range.

Scenario files are ROS 2 parameter files (``/**: {ros__parameters: ...}``): each case writes the cups
scenario with one value broken and starts a node on it (in-process on the test's context, and the
installed executables through the ament index like ``ros2 run``).
"""
from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
import yaml
from rclpy.parameter import Parameter

from avr_nodes.core.scenario import Scenario
from avr_nodes.nodes.common import ParameterError
from avr_nodes.nodes.planner import PlannerNode
from avr_nodes.nodes.termination import TerminationNode
from avr_nodes.nodes.viewpoint_policy import ViewpointPolicyNode
from support.nodes_harness import synthetic_components
from support.ros import installed

pytestmark = pytest.mark.ros

#: parameter, bad value, words the refusal must contain (the parameter and the allowed range)
CASES = {
    "D_zero": ("kernel_width_d", 0.0, ("kernel_width_d", "> 0", "kernel width D")),
    "D_negative": ("kernel_width_d", -2.5, ("kernel_width_d", "-2.5", "> 0")),
    "T_max_zero": ("t_max", 0, ("t_max", ">= 1", "T_max")),
    "unknown_reward": ("reward", "joy", ("reward", "'joy'", "entropy")),
    "unknown_policy": ("policy", "best", ("policy", "'best'", "rl", "random", "info_gain")),
    "M_zero": ("n_particles", 0, ("n_particles", ">= 1")),
    "threshold_low": ("certainty_threshold", 0.25, ("certainty_threshold", "(0.25, 1]", "k=4")),
    "threshold_high": ("certainty_threshold", 1.5, ("certainty_threshold", "(0.25, 1]")),
    "threshold_nan": ("certainty_threshold", float("nan"), ("certainty_threshold", "(0.25, 1]")),
}


def broken_scenario(tmp_path: Path, key: str, value) -> Path:
    params = Scenario.load("cups").to_params()
    params[key] = value
    path = tmp_path / f"broken_{key}.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": params}}, sort_keys=False))
    return path


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_node_refuses_a_scenario_with_a_bad_parameter(ros_context, tmp_path, case):
    key, value, words = CASES[case]
    path = broken_scenario(tmp_path, key, value)
    with pytest.raises(ValueError) as e:
        TerminationNode(context=ros_context, parameter_overrides=[Parameter("scenario", value=str(path))])
    for w in (*words, str(path)):
        assert w in str(e.value), str(e.value)


def test_a_missing_yaml_file_is_named(ros_context, tmp_path):
    missing = tmp_path / "nowhere" / "cups.yaml"
    with pytest.raises(FileNotFoundError) as e:
        TerminationNode(context=ros_context, parameter_overrides=[Parameter("scenario", value=str(missing))])
    assert str(missing) in str(e.value) and "cups, figures, clutter" in str(e.value)


def test_unreadable_yaml_and_unknown_keys_are_named(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters: [1, 2\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        Scenario.load(bad)
    flat = tmp_path / "flat.yaml"
    flat.write_text("t_max: 3\n")
    with pytest.raises(ValueError, match=r"must be a ROS 2 parameter file"):
        Scenario.load(flat)
    typo = broken_scenario(tmp_path, "t_maxx", 3)
    with pytest.raises(ValueError, match=r"unknown scenario parameter\(s\) 't_maxx' \(did you mean 't_max'\?\)"):
        Scenario.load(typo)


def test_node_parameters_name_the_allowed_values(ros_context):
    parts = synthetic_components()
    with pytest.raises(ParameterError, match=r"'policy' = 'best' is not allowed: use one of 'rl', 'random', 'info_gain'"):
        ViewpointPolicyNode(parts, context=ros_context, parameter_overrides=[Parameter("policy", value="best")])
    with pytest.raises(ParameterError, match=r"'episodes'.*must be in \[1, 100000\]"):
        PlannerNode(parts, context=ros_context, parameter_overrides=[Parameter("episodes", value=0)])
    with pytest.raises(ParameterError, match=r"'step_timeout'.*must be in \[0.1, 3600.0\]"):
        PlannerNode(parts, context=ros_context, parameter_overrides=[Parameter("step_timeout", value=-1.0)])
    with pytest.raises(ParameterError, match=r"'wire_precision'.*'float32', 'float64'"):
        from avr_nodes.nodes.feature_extractor import FeatureExtractorNode

        FeatureExtractorNode(parts, context=ros_context, parameter_overrides=[Parameter("wire_precision", value="f16")])


def test_simulator_parameters_name_the_allowed_range(ros_context, tmp_path, monkeypatch):
    pytest.importorskip("pybullet")
    from avr_sim.sim_node import ParameterError as SimParameterError
    from avr_sim.sim_node import SimulatorNode

    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path))
    for name, value, words in (("radius", 0.9, ("radius", "[0.25, 0.45]")),
                               ("elevation_min_deg", 70.0, ("elevation_min_deg", "below", "elevation_max_deg")),
                               ("motion_sigma_deg", [1.0, 2.0, 3.0], ("motion_sigma_deg", "1 or 1 values")),
                               ("encoding", "yuv", ("encoding", "mono8", "rgb8", "bgr8"))):
        overrides = [Parameter(name, value=value)]
        if name == "elevation_min_deg":
            overrides.append(Parameter("elevation_max_deg", value=40.0))
        with pytest.raises(SimParameterError) as e:
            SimulatorNode(context=ros_context, parameter_overrides=overrides)
        for w in words:
            assert w in str(e.value), str(e.value)


# --------------------------------------------------------------------------------------------- installed executables
def _run(package: str, exe: str, *args: str) -> subprocess.CompletedProcess:
    env, path = installed(package, exe)
    return subprocess.run([str(path), *args], env=env, capture_output=True, text=True, timeout=60)


def test_installed_node_exits_naming_the_bad_parameter(tmp_path):
    path = broken_scenario(tmp_path, "certainty_threshold", 1.5)
    out = _run("avr_nodes", "belief_fusion", "--ros-args", "-p", f"scenario:={path}")
    assert out.returncode != 0
    assert "certainty_threshold" in out.stderr and "(0.25, 1]" in out.stderr, out.stderr
    assert "Traceback" not in out.stderr


def test_installed_planner_exits_naming_the_bad_parameter(tmp_path):
    path = broken_scenario(tmp_path, "t_max", 0)
    out = _run("avr_nodes", "planner", "--scenario", str(path), "--no-plots")
    assert out.returncode == 2
    assert "t_max" in out.stderr and ">= 1" in out.stderr and "Traceback" not in out.stderr, out.stderr
