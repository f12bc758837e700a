"""No DDS traffic leaves loopback: capture every non-loopback interface while two nodes talk."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

EXCHANGE = r"""
import os, time
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String
assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
ctx = rclpy.Context()
rclpy.init(context=ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
a, b = Node("leak_a", context=ctx), Node("leak_b", context=ctx)
got = []
b.create_subscription(String, "leak_probe", got.append, 10)
pub = a.create_publisher(String, "leak_probe", 10)
ex = SingleThreadedExecutor(context=ctx)
ex.add_node(a); ex.add_node(b)
end = time.monotonic() + 4.0
while time.monotonic() < end:
    pub.publish(String(data="x"))
    ex.spin_once(timeout_sec=0.05)
print(len(got))
ex.shutdown(); rclpy.shutdown(context=ctx)
"""


def _interfaces() -> list[str]:
    """Non-loopback interfaces that are up (IFF_UP): the ways off this machine."""
    up = []
    for p in Path("/sys/class/net").iterdir():
        flags = int((p / "flags").read_text(), 16)
        if p.name != "lo" and flags & 0x1 and not flags & 0x8:  # IFF_UP and not IFF_LOOPBACK
            up.append(p.name)
    return sorted(up)


def test_no_dds_packet_leaves_loopback(tmp_path):
    tcpdump = shutil.which("tcpdump")
    if tcpdump is None or os.geteuid() != 0:
        pytest.skip("needs tcpdump as root (.ci/run installs it): cannot capture interfaces here")
    captures = []
    for iface in _interfaces():
        out = tmp_path / f"{iface}.pcap"
        proc = subprocess.Popen([tcpdump, "-i", iface, "-n", "-U", "-w", str(out), "udp and not port 53"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        line = proc.stderr.readline()  # "listening on ..." once the capture runs
        assert "listening" in line, f"tcpdump on {iface} did not start: {line}"
        captures.append((iface, proc, out))
    try:
        env = dict(os.environ)
        run = subprocess.run([sys.executable, "-c", EXCHANGE], capture_output=True, text=True, env=env, timeout=60)
        assert run.returncode == 0, run.stderr
        assert int(run.stdout.strip().splitlines()[-1]) > 10, "the probe nodes did not talk"
        time.sleep(0.5)
    finally:
        for _, proc, _ in captures:
            proc.terminate()
            proc.wait(timeout=10)
    for iface, _, out in captures:
        read = subprocess.run([tcpdump, "-n", "-r", str(out)], capture_output=True, text=True, timeout=30)
        packets = [p for p in read.stdout.splitlines() if p.strip()]
        assert packets == [], f"DDS traffic left the machine on {iface}: {packets[:5]}"
