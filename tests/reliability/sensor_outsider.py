"""A broken or hostile robot-side neighbour in a process of its own: floods the driver's sensor topics.

Holds no tests. ``python sensor_outsider.py SPEC_JSON`` (``spawn`` starts it, on a ROS domain of the test's own,
this machine only): a node ``spec["node"]`` publishes, with the sensor QoS a camera and an arm driver use, each
of ``spec["publish"]`` (a list of ``{"kind", ...}``):

- ``{"kind": "camera_info", "width", "height", "k"}``: a CameraInfo with these intrinsics, no distortion;
- ``{"kind": "image", "width", "height", "encoding"}``: frames of that size and encoding (mid-grey bytes);
- ``{"kind": "joint_states", "names"}``: joint states of these joints (all at 0 rad);

stamped with its clock's now, round after round at ``spec["rate_hz"]``, once each publisher has matched a
subscription; prints ``flooding`` when the first round is out and goes on until SIGINT (leaving the graph cleanly).
"""
from __future__ import annotations

import json
import subprocess
import sys
import time
from typing import Any

import outsider
import rclpy
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState

from avr_interfaces import conversions as cv
from avr_interfaces import topics

MATCH_TIMEOUT_S = 30.0
BYTES_PER_PIXEL = {"mono8": 1, "rgb8": 3, "bgr8": 3, "16UC1": 2, "32FC1": 4}


def spawn(spec: dict[str, Any], domain_id: int) -> subprocess.Popen:
    """Start the sensor outsider with ``spec`` on ROS domain ``domain_id``, discovery on this machine only."""
    return outsider.spawn(spec, domain_id, script=__file__)


def wait_flooding(proc: subprocess.Popen, timeout: float = 60.0) -> None:
    """Block until the outsider says its first round is out."""
    line = proc.stdout.readline() if proc.stdout is not None else ""
    if not line.startswith("flooding"):
        _, err = proc.communicate(timeout=timeout)
        raise AssertionError(f"the sensor outsider did not start (exit {proc.returncode}): {line}{err}")


def _message(item: dict[str, Any], stamp: int) -> Any:
    header = cv.make_header(stamp, "camera_optical")
    kind = item["kind"]
    if kind == "camera_info":
        msg = CameraInfo(header=header, width=int(item["width"]), height=int(item["height"]))
        msg.distortion_model = "plumb_bob"
        msg.d = [0.0] * 5
        msg.k = [float(v) for v in item["k"]]
        return msg
    if kind == "image":
        w, h, enc = int(item["width"]), int(item["height"]), str(item["encoding"])
        step = w * BYTES_PER_PIXEL[enc]
        return Image(header=header, width=w, height=h, encoding=enc, step=step, data=bytes([128]) * (step * h))
    if kind == "joint_states":
        names = [str(n) for n in item["names"]]
        return JointState(header=cv.make_header(stamp, "base_link"), name=names, position=[0.0] * len(names))
    raise ValueError(f"unknown kind {kind!r}")


TOPIC = {"camera_info": (CameraInfo, topics.CAMERA_INFO.name), "image": (Image, topics.CAMERA_IMAGE.name),
         "joint_states": (JointState, topics.ROBOT_JOINT_STATES.name)}


def _main(spec: dict[str, Any]) -> int:
    rclpy.init()
    node = rclpy.create_node(spec.get("node", "sensor_outsider"))
    items = list(spec["publish"])
    pubs = [node.create_publisher(*TOPIC[i["kind"]], qos_profile_sensor_data) for i in items]
    period = 1.0 / float(spec.get("rate_hz", 100.0))
    try:
        deadline = time.monotonic() + MATCH_TIMEOUT_S
        while any(p.get_subscription_count() < 1 for p in pubs):
            if time.monotonic() > deadline:
                print("not matched", file=sys.stderr)
                return 3
            time.sleep(0.02)
        first = True
        while True:
            stamp = node.get_clock().now().nanoseconds
            for item, pub in zip(items, pubs):
                pub.publish(_message(item, stamp))
            if first:
                print("flooding", flush=True)
                first = False
            time.sleep(period)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(_main(json.loads(sys.argv[1])))
