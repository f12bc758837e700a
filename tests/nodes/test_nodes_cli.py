"""The installed executables (through the ament index, like ``ros2 run``) refuse bad input with clear errors."""
from __future__ import annotations

import subprocess

import pytest

from support.ros import installed

ros2_run = pytest.importorskip("ros2_run")


def _run(package: str, exe: str, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    env, path = installed(package, exe)
    return subprocess.run([str(path), *args], env=env, capture_output=True, text=True, timeout=timeout)


def test_every_node_is_installed():
    env = ros2_run.workspace_env()
    for exe in ("planner", "feature_extractor", "belief_fusion", "viewpoint_policy", "termination"):
        assert ros2_run.find_executable("avr_nodes", exe, env).is_file()


def test_planner_names_an_unknown_scenario():
    out = _run("avr_nodes", "planner", "--scenario", "no_such_scenario")
    assert out.returncode == 2
    assert "no_such_scenario" in out.stderr and "cups" in out.stderr and "Traceback" not in out.stderr


def test_planner_refuses_bad_arguments():
    out = _run("avr_nodes", "planner", "--episodes", "0")
    assert out.returncode == 2 and "--episodes must be >= 1" in out.stderr
    out = _run("avr_nodes", "planner", "--policy", "best")
    assert out.returncode == 2 and "invalid choice" in out.stderr


def test_a_node_names_a_bad_parameter():
    out = _run("avr_nodes", "termination", "--ros-args", "-p", "scenario:=no_such_scenario")
    assert out.returncode != 0
    assert "no_such_scenario" in out.stderr and "Traceback" not in out.stderr
