"""A hostile or broken neighbour in a process of its own, on the test's ROS domain (this machine only).

Holds no tests. ``python outsider.py SPEC_JSON`` (``spawn`` starts it): a node ``spec["node"]``
subscribes to the topics ``spec["subscribe"]`` (if any; the messages are ignored), waits until its
publishers have matched ``spec["wait_for"]`` (topic name -> number of subscriptions), publishes
``spec["messages"]`` (each ``{"topic", "data"}``: a std_msgs/String payload) one by one, each acknowledged by every
reader, then ``spec["flood"]`` (``{"count", "chars"}``: announcements on ``avr/node_info`` of node names
``stranger-<i>``, padded to about ``chars`` characters; with ``"valid"`` their fingerprints are right), prints ``sent <n>`` and, with ``spec["stay"]``, stays
until SIGINT (leaving the graph cleanly), else leaves at once. With ``spec["stream"]``
(``{"topic", "data": [payloads], "publishers": k}``) it then publishes the payloads round after
round, as fast as it can and without waiting for acknowledgements, from ``k`` publishers of nodes
``<node>_<i>`` (a flood), until SIGINT. The graph's QoS is ``avr_interfaces.topics``'.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import rclpy
from rclpy.duration import Duration
from std_msgs.msg import String

from avr_interfaces import topics
from avr_interfaces.payloads import NodeInfo
from avr_nodes.nodes.consistency import fingerprint
from support.ros import offset_domain

REPO = Path(__file__).resolve().parents[2]
MATCH_TIMEOUT_S = 30.0


def domain(k: int) -> int:
    """A ROS domain of one test's own, ``k`` steps from the run's (``support.ros.offset_domain``): an outsider's
    endpoints linger after it is gone when its goodbye is lost (until their lease expires), and a later test must
    not see them (a publisher of ``avr/episode`` that lingers is a second planner). No two tests share an offset
    within a worker's band (``tests/nodes/test_harness_ros.py`` checks every literal offset of the suite)."""
    return offset_domain(k)


def spawn(spec: dict[str, Any], domain_id: int, script: str = __file__) -> subprocess.Popen:
    """Start the outsider ``script`` (this one, or another that reads a JSON spec, e.g. sensor_outsider) with
    ``spec`` on ROS domain ``domain_id``, discovery on this machine only."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(str(REPO / d) for d in ("avr_interfaces", "avr_nodes", "tests"))
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain_id))
    return subprocess.Popen([sys.executable, script, json.dumps(spec)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def wait_sent(proc: subprocess.Popen, timeout: float = 60.0) -> int:
    """Block until the outsider says it has sent everything; returns how many messages it sent."""
    line = proc.stdout.readline() if proc.stdout is not None else ""
    if not line.startswith("sent "):
        _, err = proc.communicate(timeout=timeout)
        raise AssertionError(f"the outsider did not send (exit {proc.returncode}): {line}{err}")
    return int(line.split()[1])


def leave(proc: subprocess.Popen) -> str:
    """SIGINT (a clean goodbye: its endpoints leave the graph at once), then wait; returns its stderr."""
    if proc.poll() is None:
        proc.send_signal(2)
    try:
        _, err = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    return err or ""


def _main(spec: dict[str, Any]) -> int:
    rclpy.init()
    node = rclpy.create_node(spec.get("node", "outsider"))
    pubs: dict[str, Any] = {}

    def publisher(name: str) -> Any:
        if name not in pubs:
            pubs[name] = topics.create_publisher(node, topics.BY_NAME[name])
        return pubs[name]

    subs = [topics.create_subscription(node, topics.BY_NAME[name], lambda _msg: None)
            for name in spec.get("subscribe", [])]  # a reader that acknowledges while it runs
    try:
        wanted = dict(spec.get("wait_for", {}))
        for name in wanted:
            publisher(name)
        for m in spec.get("messages", []):
            publisher(m["topic"])
        deadline = time.monotonic() + MATCH_TIMEOUT_S
        while any(pubs[n].get_subscription_count() < k for n, k in wanted.items()):
            if time.monotonic() > deadline:
                print(f"not matched: {({n: pubs[n].get_subscription_count() for n in wanted})}", file=sys.stderr)
                return 3
            time.sleep(0.02)
        sent = 0
        for m in spec.get("messages", []):
            pubs[m["topic"]].publish(String(data=m["data"]))
            pubs[m["topic"]].wait_for_all_acked(Duration(seconds=10))
            sent += 1
        flood = spec.get("flood")
        if flood:
            pub = publisher(topics.NODE_INFO.name)
            settings = {"pad": "x" * int(flood["chars"])}
            sign = fingerprint(settings) if flood.get("valid") else "f" * 16
            for i in range(int(flood["count"])):
                info = NodeInfo(f"stranger-{i}", "termination", "cups", sign, settings)
                pub.publish(info.to_msg())
                pub.wait_for_all_acked(Duration(seconds=10))
                sent += 1
        print(f"sent {sent}", flush=True)
        stream = spec.get("stream")
        if stream:
            _stream(node, stream)
        if spec.get("stay"):
            while True:
                time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        for sub in subs:
            node.destroy_subscription(sub)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _stream(node: Any, stream: dict[str, Any]) -> None:
    """Publish ``stream["data"]`` round after round from ``stream["publishers"]`` publishers
    until SIGINT."""
    t = topics.BY_NAME[stream["topic"]]
    count = int(stream.get("publishers", 1))
    senders = [rclpy.create_node(f"{node.get_name()}_{i}") for i in range(count)]
    pubs = [topics.create_publisher(n, t) for n in senders]
    msgs = [String(data=d) for d in stream["data"]]
    try:
        while True:
            for i, msg in enumerate(msgs):
                pubs[i % len(pubs)].publish(msg)
    finally:
        for n in senders:
            n.destroy_node()


if __name__ == "__main__":
    raise SystemExit(_main(json.loads(sys.argv[1])))
