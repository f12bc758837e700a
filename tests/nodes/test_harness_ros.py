"""The in-process harness: two nodes on one context exchange an Image; another domain sees nothing."""
from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

from support.ros import DOMAIN_BAND, TEST_DOMAIN_ID, offset_domain, other_domain_id, spin_until

pytestmark = pytest.mark.ros


def _image(msg_cls, value: int):
    msg = msg_cls()
    msg.height, msg.width, msg.encoding, msg.step = 8, 8, "mono8", 8
    msg.data = bytes(np.full(64, value, dtype=np.uint8))
    return msg


def test_discovery_is_local_and_domain_is_per_run():
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert os.environ["ROS_DOMAIN_ID"] == os.environ["AVR_TEST_DOMAIN_ID"]


def test_offset_domains_stay_in_the_processs_band_and_off_its_own_domain():
    """Every domain a test takes k steps away lies in this process's band (a pytest-xdist worker's own band, so
    the two workers of `make test` never share one), in [1, 100], and is never the run's own."""
    first, count = DOMAIN_BAND
    assert 1 <= first and first + count - 1 <= 100 and first <= TEST_DOMAIN_ID < first + count
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    if worker is not None:  # gw0 owns the first band, gw1 the second, ...
        assert first == 1 + int(worker[2:]) * count
    for k in (1, 29, 37, 49, 71, 93, 99):
        d = offset_domain(k)
        assert first <= d < first + count and d != TEST_DOMAIN_ID
    with pytest.raises(ValueError, match="own domain"):
        offset_domain(count)


def test_two_nodes_exchange_an_image(ros_context):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import Image

    pub_node = Node("harness_pub", context=ros_context)
    sub_node = Node("harness_sub", context=ros_context)
    got: list[Image] = []
    sub_node.create_subscription(Image, "harness/image", got.append, 10)
    pub = pub_node.create_publisher(Image, "harness/image", 10)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(pub_node)
    ex.add_node(sub_node)
    try:
        assert spin_until(ex, lambda: pub.get_subscription_count() > 0, 10.0)
        pub.publish(_image(Image, 7))
        assert spin_until(ex, lambda: len(got) > 0, 10.0)
        assert got[0].encoding == "mono8" and bytes(got[0].data) == bytes([7] * 64)
    finally:
        ex.shutdown()
        pub_node.destroy_node()
        sub_node.destroy_node()


def test_another_domain_does_not_see_it(ros_context_factory):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import Image

    here = ros_context_factory()
    there = ros_context_factory(other_domain_id())
    pub_node = Node("iso_pub", context=here)
    same_node = Node("iso_same", context=here)
    other_node = Node("iso_other", context=there)
    same: list[Image] = []
    other: list[Image] = []
    same_node.create_subscription(Image, "harness/iso", same.append, 10)
    other_node.create_subscription(Image, "harness/iso", other.append, 10)
    pub = pub_node.create_publisher(Image, "harness/iso", 10)
    ex_here = SingleThreadedExecutor(context=here)
    ex_there = SingleThreadedExecutor(context=there)
    ex_here.add_node(pub_node)
    ex_here.add_node(same_node)
    ex_there.add_node(other_node)
    try:
        assert spin_until(ex_here, lambda: pub.get_subscription_count() > 0, 10.0)
        for i in range(5):
            pub.publish(_image(Image, i))
            ex_here.spin_once(timeout_sec=0.05)
            ex_there.spin_once(timeout_sec=0.05)
        assert spin_until(ex_here, lambda: len(same) == 5, 5.0)
        spin_until(ex_there, lambda: False, 1.0)
        assert other == [] and pub.get_subscription_count() == 1
    finally:
        ex_here.shutdown()
        ex_there.shutdown()
        for n in (pub_node, same_node, other_node):
            n.destroy_node()


def test_no_two_tests_take_the_same_domain_offset_within_a_band():
    """A test's processes and outsiders get ``offset_domain(k)`` / ``outsider.domain(k)``, the k-th domain of the
    worker's band. Endpoints can linger after a process is gone, so two tests whose k agree modulo the band's size
    (50 with `make test`'s two workers) could see each other's lingering planner: every literal k of the suite
    must differ from the others modulo 50 (and not be 0 modulo 50, the run's own domain)."""
    pattern = re.compile(r"(?:offset_domain|outsider\.domain|[^_\w]domain)\((\d+)\)")
    seen: dict[int, list[str]] = {}
    for path in sorted(Path(__file__).resolve().parents[1].rglob("*.py")):
        for k in pattern.findall(path.read_text()):
            seen.setdefault(int(k) % 50, []).append(f"{path.name}:{k}")
    shared = {r: where for r, where in seen.items() if len(where) > 1 or r == 0}
    assert not shared, shared
