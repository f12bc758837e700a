"""What a ROS user sees: the MarkerArray (view hemisphere, camera path, next planned viewpoint in ``avr_object``), and
an outside observer -- this test's process -- that watches a ``planner --layout robot`` run in another process and
sees the standard types of the robot boundary and the belief, pose estimate and next move in ``avr_object``."""
from __future__ import annotations

import shlex
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import Marker

from avr_interfaces import conversions as cv
from avr_interfaces import frames, topics
from support.nodes_harness import spinning
from support.ros import installed

REPO = Path(__file__).resolve().parents[2]


def test_the_marker_array_shows_hemisphere_path_and_next_viewpoint_in_the_object_frame():
    path = [[30.0], [120.0]]
    out = cv.viewing_markers(path, [200.0], 0.4, cv.make_header(5, frames.OBJECT), elevation_deg=20.0)
    sphere, line, nxt = out.markers
    assert all(m.header.frame_id == frames.OBJECT == "avr_object" and m.ns == "avr" for m in out.markers)
    assert (sphere.type, line.type, nxt.type) == (Marker.POINTS, Marker.LINE_STRIP, Marker.SPHERE)
    assert len(sphere.points) == 8 * 36  # elevations 10..80 every 10 degrees, azimuths every 10 degrees
    assert all(abs(np.linalg.norm([p.x, p.y, p.z]) - 0.4) < 1e-9 for p in sphere.points)
    assert all(p.z > 0 for p in sphere.points)  # the upper hemisphere: the band [10, 80] degrees
    first = line.points[0]
    el, az = np.radians(20.0), np.radians(30.0)
    assert np.allclose([first.x, first.y, first.z], 0.4 * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az),
                                                                    np.sin(el)]))
    assert len(line.points) == 2 and nxt.action == Marker.ADD
    q = nxt.pose.position
    assert np.degrees(np.arctan2(q.y, q.x)) % 360 == pytest.approx(200.0)
    done = cv.viewing_markers(path, None, 0.4, elevation_deg=20.0)
    assert done.markers[2].action == Marker.DELETE  # no next viewpoint: the sphere goes
    with pytest.raises(cv.ConversionError, match="radius"):
        cv.viewing_markers(path, None, 0.0)


class Observer(Node):
    """Subscribes to what an outside tool (RViz, a bag recorder) would, and keeps what it sees."""

    def __init__(self, **kw):
        super().__init__("outside_observer", **kw)
        self.seen: dict[str, list] = {}
        sensor = qos_profile_sensor_data
        for t in (topics.JOINT_TRAJECTORY,):
            topics.create_subscription(self, t, self._keep(t.name))
        for name, kind in ((topics.ROBOT_JOINT_STATES.name, JointState), (topics.CAMERA_IMAGE.name, Image),
                           (topics.CAMERA_INFO.name, CameraInfo)):
            self.create_subscription(kind, name, self._keep(name), sensor)
        for t in (topics.MARKERS, topics.BELIEF, topics.POSE_ESTIMATE, topics.NEXT_MOVE, topics.IMAGE,
                  topics.CAMERA_POSE, topics.DECISION):
            topics.create_subscription(self, t, self._keep(t.name))

    def _keep(self, name):
        def keep(msg):
            self.seen.setdefault(name, []).append(msg)
        return keep


def _quick_scenario(tmp_path):
    """A quick cups scenario file whose model is built into ``tmp_path / 'cache'`` (the planner's process loads it)."""
    from avr_nodes.nodes import components
    from support.nodes_harness import quick_cups

    pipe = quick_cups(tmp_path / "cache")
    try:
        parts = components.from_pipeline(pipe)
        return pipe.scenario.save(tmp_path / "cups.yaml"), parts.simulator_settings
    finally:
        pipe.close()


def _watch(ros_context, argv, env):
    """Run ``argv`` in another process while an Observer in this one watches the graph: (the run's stdout, the
    messages it saw by topic, the topic types it saw on the graph)."""
    observer = Observer(context=ros_context)
    types: dict[str, set[str]] = {}
    with spinning(ros_context, [observer]):
        time.sleep(0.5)
        proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 300
        while proc.poll() is None and time.monotonic() < deadline:  # what `ros2 topic list -t` would show
            for name, kinds in observer.get_topic_names_and_types():
                types.setdefault(name.lstrip("/"), set()).update(kinds)
            time.sleep(0.05)
        out, err = proc.communicate(timeout=max(1.0, deadline - time.monotonic()))
        time.sleep(0.5)
    assert proc.returncode == 0, err[-3000:]
    assert "decision:" in out
    return out, observer.seen, types


def _check_standard_types(seen, types, camera_size):
    """The robot boundary's standard types on the graph (the few trajectories may pass before this process's
    subscription is matched: the graph shows their publisher and type), the camera at ``camera_size``, and belief,
    pose estimate, next move and markers in ``avr_object``."""
    expected = {topics.JOINT_TRAJECTORY.name: "trajectory_msgs/msg/JointTrajectory",
                topics.ROBOT_JOINT_STATES.name: "sensor_msgs/msg/JointState", topics.CAMERA_IMAGE.name:
                "sensor_msgs/msg/Image", topics.CAMERA_INFO.name: "sensor_msgs/msg/CameraInfo",
                topics.MARKERS.name: "visualization_msgs/msg/MarkerArray"}
    absent = {n: k for n, k in expected.items() if k not in types.get(n, set())}
    assert not absent, f"not on the graph: {absent}; it had {types}"
    missing = [n for n in (topics.ROBOT_JOINT_STATES.name, topics.CAMERA_IMAGE.name,
                           topics.CAMERA_INFO.name, topics.MARKERS.name, topics.BELIEF.name, topics.POSE_ESTIMATE.name,
                           topics.IMAGE.name) if not seen.get(n)]
    assert not missing, f"the observer saw nothing on {missing}; it saw {sorted(seen)}"
    assert all(isinstance(m, JointTrajectory) for m in seen.get(topics.JOINT_TRAJECTORY.name, []))
    assert "panda_joint1" in seen[topics.ROBOT_JOINT_STATES.name][-1].name
    info = seen[topics.CAMERA_INFO.name][-1]
    assert info.header.frame_id == frames.CAMERA_OPTICAL and (info.width, info.height) == camera_size
    for name in (topics.BELIEF.name, topics.POSE_ESTIMATE.name, topics.MARKERS.name):
        msgs = seen[name]
        frame_ids = {m.markers[0].header.frame_id for m in msgs} if name == topics.MARKERS.name else \
            {m.header.frame_id for m in msgs}
        assert frame_ids == {frames.OBJECT}, (name, frame_ids)
    views = len(seen[topics.IMAGE.name])
    assert seen.get(topics.NEXT_MOVE.name), "no next move (cups decides after 2 or more views with random moves)"
    assert {m.header.frame_id for m in seen[topics.NEXT_MOVE.name]} == {frames.OBJECT}
    path = seen[topics.MARKERS.name][-1].markers[1].points
    assert 1 <= len(path) <= views  # the camera path of the last episode: one point per capture of it


@pytest.mark.ros
@pytest.mark.sim
def test_an_outside_process_sees_the_standard_types_during_a_robot_layout_run(ros_context, tmp_path):
    pytest.importorskip("pybullet")
    scenario, sim = _quick_scenario(tmp_path)
    env, exe = installed("avr_nodes", "planner")
    out, seen, types = _watch(ros_context, [str(exe), "--layout", "robot", "--mode", "evaluate", "--policy", "random",
                                     "--scenario", str(scenario), "--cache-dir", str(tmp_path / "cache"), "--seed",
                                     "1", "--no-record", "--no-plots", "--no-progress"], env)
    assert "planner: mode evaluate" in out
    _check_standard_types(seen, types, (sim["width"], sim["height"]))  # the robot layout's camera: the model's size
    assert len(seen[topics.MARKERS.name][-1].markers[1].points) == len(seen[topics.IMAGE.name])  # one episode


def _demo_command(args):
    """What ``make demo ARGS=...`` runs (``make -n``: printed, not run): the command after the bootstrap."""
    out = subprocess.run(["make", "-n", "-s", "demo", f"ARGS={args}"], cwd=REPO, capture_output=True, text=True,
                         timeout=60, check=True).stdout.strip().splitlines()
    return shlex.split(out[-1])


@pytest.mark.ros
@pytest.mark.sim
def test_an_outside_process_sees_the_standard_types_during_make_demo(ros_context, tmp_path):
    pytest.importorskip("pybullet")
    if shutil.which("make") is None:
        pytest.skip("no make on this machine")
    scenario, sim = _quick_scenario(tmp_path)
    argv = _demo_command(f"--episodes 2 --scenario {scenario} --cache-dir {tmp_path / 'cache'} --policy random "
                         "--no-record --no-plots --no-progress")
    assert argv[1:4] == ["tools/ros2_run.py", "avr_nodes", "planner"] and "--layout" in argv
    env, exe = installed("avr_nodes", "planner")
    out, seen, types = _watch(ros_context, [str(exe), *argv[4:]], env)
    assert "planner: mode recognize, 2 episode(s)" in out  # the demo: operation, no scoring
    assert out.count("decision:") == 2 and "WRONG" not in out
    _check_standard_types(seen, types, (sim["width"], sim["height"]))
