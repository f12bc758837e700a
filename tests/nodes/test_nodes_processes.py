"""The graph across processes (localhost discovery, the run's ROS_DOMAIN_ID): a simulator in another process,
and an external subscriber that sees images, beliefs and the decision with the documented types."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from avr_nodes.nodes.planner import PlannerNode, make_graph_nodes
from support.nodes_harness import FakeSimulator, spinning, synthetic_components
from support.ros import TEST_DOMAIN_ID

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]

SIMULATOR = """
import rclpy
from rclpy.executors import ExternalShutdownException
from support.nodes_harness import FakeSimulator
rclpy.init()
node = FakeSimulator()
print("ready", flush=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""

WATCHER = """
import json, time
import rclpy
from rclpy.node import Node
from avr_interfaces import topics
rclpy.init()
node = Node("external_watcher")
types, decisions = {}, []
def keep(name):
    def cb(msg):
        types.setdefault(name, type(msg).__module__.split(".")[0] + "/msg/" + type(msg).__name__)
        if name == topics.DECISION.name:
            decisions.append(msg.data)
    return cb
subs = [topics.create_subscription(node, t, keep(t.name)) for t in (topics.IMAGE, topics.BELIEF, topics.DECISION)]
print("ready", flush=True)
deadline = time.monotonic() + 60
while not decisions and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
print(json.dumps({"types": types, "decision": decisions[0] if decisions else None}), flush=True)
"""


def _spawn(code: str) -> subprocess.Popen:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(TEST_DOMAIN_ID)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONPATH"] = os.pathsep.join(str(ROOT / p) for p in ("avr_interfaces", "avr_nodes", "sim", "tests"))
    proc = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    line = proc.stdout.readline()
    if line.strip() != "ready":
        proc.kill()
        raise AssertionError(f"helper process did not start: {line!r} {proc.stderr.read()}")
    return proc


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_simulator_in_another_process(ros_context):
    parts = synthetic_components()
    sim = _spawn(SIMULATOR)
    try:
        nodes = make_graph_nodes(parts, ros_context, "random", with_simulator=False)
        planner = PlannerNode(parts, context=ros_context)
        with spinning(ros_context, [*nodes, planner]):
            planner.wait_for_graph(timeout=30.0)
            res = planner.run_episode(0, 4)
        assert res.decision is not None and res.decision.views == len(res.steps) >= 1
        assert all(s.true_pose is not None for s in res.steps)  # ground truth came over from the other process
    finally:
        _stop(sim)


def test_external_subscriber_sees_images_beliefs_and_decision(ros_context):
    parts = synthetic_components()
    watcher = _spawn(WATCHER)
    try:
        nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=FakeSimulator)
        planner = PlannerNode(parts, context=ros_context)
        with spinning(ros_context, [*nodes, planner]):
            planner.wait_for_graph(timeout=30.0)
            deadline = time.monotonic() + 30
            while planner.pub_decision.get_subscription_count() < 1 and time.monotonic() < deadline:
                time.sleep(0.05)
            while planner.count_subscribers("avr/belief") < 4 and time.monotonic() < deadline:
                time.sleep(0.05)  # viewpoint_policy, termination, planner and the watcher
            res = planner.run_episode(0, 2)
            out, err = watcher.communicate(timeout=60)
    finally:
        _stop(watcher)
    report = json.loads(out.strip().splitlines()[-1])
    assert report["types"] == {"avr/image": "sensor_msgs/msg/Image", "avr/belief": "sensor_msgs/msg/PointCloud2",
                               "avr/decision": "std_msgs/msg/String"}, err
    decision = json.loads(report["decision"])
    assert decision["class"] == res.decision.class_name and decision["views"] == res.decision.views
