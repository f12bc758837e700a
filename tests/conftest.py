"""Test harness.

Before anything imports rclpy: DDS discovery is restricted to this machine and the run gets a
ROS domain of its own, so parallel runs (and other users of the machine) never see each other.
Every rclpy test gets a fresh ``rclpy.Context`` from the ``ros_context`` fixture and passes it to
every node and executor; ``support.ros.spin_until`` spins an executor until a condition holds or a timeout.
"""
from __future__ import annotations

import os
import signal

# A shell without job control starts a background job (`make test &`, `nohup ... &`) with SIGINT ignored, and every
# process it starts inherits that: Python then installs no KeyboardInterrupt handler, and the tests that press
# Ctrl-C on a planner, an experiment or a recorder would see it ignored. The tests' processes take Ctrl-C as a user's
# terminal does (a Python handler is reset to the default in each child, which then installs its own).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# A per-run domain in [1, 100] (the range whose DDS ports never collide), unless set for the run.
os.environ.setdefault("AVR_TEST_DOMAIN_ID", str(1 + os.getpid() % 100))
# Under pytest-xdist (`make test` runs the suite on both cores) worker i of n owns the i-th of n equal bands of
# [1, 100]: its domain, and every domain its tests take k steps away (support.ros.offset_domain), stay in its band,
# so no test of one worker ever shares a domain with a test of another.
_WORKER = os.environ.get("PYTEST_XDIST_WORKER", "")
if _WORKER.startswith("gw") and "AVR_TEST_DOMAIN_BAND" not in os.environ:
    _size = 100 // max(1, int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")))
    _start = 1 + int(_WORKER[2:]) * _size
    os.environ["AVR_TEST_DOMAIN_ID"] = str(_start + (int(os.environ["AVR_TEST_DOMAIN_ID"]) - 1) % _size)
    os.environ["AVR_TEST_DOMAIN_BAND"] = f"{_start},{_size}"
os.environ["ROS_DOMAIN_ID"] = os.environ["AVR_TEST_DOMAIN_ID"]
os.environ.setdefault("MPLBACKEND", "Agg")
# the graph's Fast DDS profile (fast heartbeats), as every avr process uses it (avr_interfaces.qos)
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", os.path.join(os.path.dirname(__file__), "..", "avr_interfaces",
                                                                 "avr_interfaces", "fastdds_profiles.xml"))

from collections.abc import Callable, Iterator  # noqa: E402

import pytest  # noqa: E402

from support.ros import TEST_DOMAIN_ID, spin_until  # noqa: E402


def _context(domain_id: int):
    rclpy = pytest.importorskip("rclpy")
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    return ctx


@pytest.fixture
def ros_context() -> Iterator[object]:
    """A fresh rclpy.Context on the run's domain, shut down after the test."""
    import rclpy

    ctx = _context(TEST_DOMAIN_ID)
    try:
        yield ctx
    finally:
        if ctx.ok():
            rclpy.shutdown(context=ctx)


@pytest.fixture
def ros_context_factory() -> Iterator[Callable[[int], object]]:
    """Make extra contexts (e.g. on another domain); all are shut down after the test."""
    import rclpy

    made: list[object] = []

    def make(domain_id: int = TEST_DOMAIN_ID):
        ctx = _context(domain_id)
        made.append(ctx)
        return ctx

    try:
        yield make
    finally:
        for ctx in made:
            if ctx.ok():
                rclpy.shutdown(context=ctx)


@pytest.fixture
def spin() -> Callable[..., bool]:
    return spin_until
