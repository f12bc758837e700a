"""The test run's ROS environment: its own DDS domain on this machine only, spinning helpers, installed executables.

``tests/conftest.py`` sets the environment before anything imports rclpy; this module only reads it.
"""
from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

import pytest

TEST_DOMAIN_ID = int(os.environ.get("ROS_DOMAIN_ID", os.environ.get("AVR_TEST_DOMAIN_ID", "1")))
REPO = Path(__file__).resolve().parents[2]


#: the band of ROS domains this process's tests use, (first, count): all of [1, 100] in a plain run, the worker's
#: own band under pytest-xdist (tests/conftest.py)
DOMAIN_BAND = tuple(int(v) for v in os.environ.get("AVR_TEST_DOMAIN_BAND", "1,100").split(","))


def offset_domain(k: int) -> int:
    """The ROS domain ``k`` steps from the run's, inside this process's band: a test's own domain for the processes
    it starts, away from the in-process graphs of the other tests. ValueError when ``k`` lands on the run's own."""
    first, count = DOMAIN_BAND
    if k % count == 0:
        raise ValueError(f"domain offset {k} is the run's own domain in a band of {count}")
    return first + (TEST_DOMAIN_ID - first + k) % count


def other_domain_id() -> int:
    """A domain different from the run's, for isolation tests."""
    return offset_domain(1)


def spin_until(executor, condition: Callable[[], bool], timeout: float = 10.0, step: float = 0.02) -> bool:
    """Spin ``executor`` until ``condition()`` is true or ``timeout`` seconds pass; return the condition."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        executor.spin_once(timeout_sec=step)
    return bool(condition())


def installed(package: str, executable: str, domain_id: int | None = None,
              **extra_env: str) -> tuple[dict[str, str], Path]:
    """The workspace environment (this run's DDS domain or ``domain_id``, localhost only, ``extra_env``) and
    the installed executable, as ``ros2 run`` finds it; skips the test when the workspace is not built."""
    ros2_run = pytest.importorskip("ros2_run")
    try:
        env = ros2_run.workspace_env()
    except FileNotFoundError as err:
        pytest.skip(str(err))
    env.update(ROS_DOMAIN_ID=str(TEST_DOMAIN_ID if domain_id is None else domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", **extra_env)
    return env, ros2_run.find_executable(package, executable, env)
