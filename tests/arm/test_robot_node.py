"""avr_sim's stand-in ``robot`` node for any arm configuration and object set: its parameters, the playback of
multi-point trajectories (and the one-point form), and the placement with its acknowledgement. The node's methods
are called directly with its clock read replaced: what it computes, not when its timers fire."""
from __future__ import annotations

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from avr_interfaces import conversions as cv
from avr_nodes.core.params import ParameterError

pytestmark = [pytest.mark.ros, pytest.mark.sim]

QUIET = {"joint_noise_sigma_rad": 0.0, "camera_rate_hz": 0.0, "width": 32, "height": 32}


def _robot(ctx, tmp_path, **params):
    pytest.importorskip("pybullet")
    from avr_sim.robot_node import RobotNode

    return RobotNode({**QUIET, "cache_dir": str(tmp_path), **params}, context=ctx)


def _trajectory(names, times, positions, velocities=None):
    msg = JointTrajectory()
    msg.joint_names = list(names)
    for i, t in enumerate(times):
        pt = JointTrajectoryPoint()
        pt.positions = [float(v) for v in positions[i]]
        if velocities is not None:
            pt.velocities = [float(v) for v in velocities[i]]
        ns = int(round(t * 1e9))
        pt.time_from_start = Duration(sec=ns // 10**9, nanosec=ns % 10**9)
        msg.points.append(pt)
    return msg


class Clock:
    def __init__(self, node):
        self.ns = 10**12
        node._now = lambda: self.ns

    def at(self, seconds):
        self.ns = 10**12 + int(round(seconds * 1e9))


def test_the_robot_takes_an_object_set_file_and_an_arm_configuration(ros_context, tmp_path):
    sets = tmp_path / "toys4.yaml"
    sets.write_text(yaml.safe_dump({"name": "toys4", "classes": [
        {"name": f"toy{i}", "mesh": f"pybullet_data:random_urdfs/{n:03d}/{n:03d}.obj", "size_m": 0.1}
        for i, n in enumerate((120, 121, 122, 123))]}))
    robot = _robot(ros_context, tmp_path, object_set=str(sets), arm_config="iiwa_fixed", object="toy2")
    try:
        assert robot.scene.stage.current == "toy2"
        assert robot.movable == [f"lbr_iiwa_joint_{i}" for i in range(1, 8)] == robot.names  # no turntable
    finally:
        robot.destroy_node()
    for key, value, why in (("object_set", str(tmp_path / "none.yaml"), "none.yaml"),
                            ("object_set", "toys", "unknown object set 'toys'"),
                            ("arm_config", str(tmp_path / "arm.yaml"), "cannot read the arm configuration")):
        with pytest.raises(ParameterError, match=rf"robot: parameter '{key}': .*{why}"):
            _robot(ros_context, tmp_path, **{key: value})


def test_a_multi_point_trajectory_is_played_back_through_its_points(ros_context, tmp_path):
    robot = _robot(ros_context, tmp_path, arm_config="iiwa_fixed", time_scale=0.5)
    try:
        clock = Clock(robot)
        names = robot.movable
        q0 = robot.q.copy()
        times = np.array([0.4, 1.0, 2.0])
        pos = q0 + np.array([[0.1] * 7, [0.3] * 7, [0.2] * 7]) * np.linspace(0.5, 1.0, 7)
        vel = np.array([[0.3] * 7, [0.1] * 7, [0.0] * 7])
        order = [6, 2, 0, 1, 5, 3, 4]  # any order of the joints
        msg = _trajectory([names[i] for i in order], times, pos[:, order], vel[:, order])
        robot.on_trajectory(msg)
        assert robot.trajectories == 1
        seen = {}
        for t in (0.0, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0, 1.5):  # robot time: the trajectory's times x 0.5
            clock.at(t)
            robot.tick()
            seen[t] = robot.q.copy()
        assert np.allclose(seen[0.0], q0)
        for t, q in zip(times * 0.5, pos):  # through every point, then at rest at the last
            assert np.allclose(seen[round(t, 2)], q, atol=1e-9)
        assert np.allclose(seen[1.5], pos[-1]) and robot._motion is None
        between = seen[0.35]  # on the cubic between points 1 and 2, not on their straight line
        line = pos[0] + (0.35 - 0.2) / 0.3 * (pos[1] - pos[0])
        assert not np.allclose(between, line, atol=1e-4)
        assert np.all((between > np.minimum(pos[0], pos[1]) - 0.05) & (between < np.maximum(pos[0], pos[1]) + 0.05))
    finally:
        robot.destroy_node()


def test_the_one_point_form_still_reaches_its_goal_and_partial_trajectories_hold_the_rest(ros_context, tmp_path):
    robot = _robot(ros_context, tmp_path)  # the shipped Panda with its turntable
    try:
        clock = Clock(robot)
        assert robot.movable[-1] == "turntable_joint" and len(robot.names) == 10
        goal = robot.q[[*range(7), 9]] + 0.2
        robot.on_trajectory(cv.joint_trajectory_to_msg(robot.movable, goal, 2.0))
        clock.at(0.5)
        robot.tick()
        mid = robot.q.copy()
        clock.at(2.0)
        robot.tick()
        assert np.allclose(robot.q[[*range(7), 9]], goal) and not np.allclose(mid[[*range(7), 9]], goal)
        assert np.allclose(robot.q[7:9], 0.04)  # the locked fingers
        assert robot.scene.stage.yaw_deg == pytest.approx(np.degrees(goal[-1]) % 360.0)
        # only joint 1 named: the others stay
        before = robot.q.copy()
        robot.on_trajectory(cv.joint_trajectory_to_msg(["panda_joint1"], [before[0] - 0.3], 1.0))
        clock.at(3.5)
        robot.tick()
        assert robot.q[0] == pytest.approx(before[0] - 0.3) and np.allclose(robot.q[1:], before[1:])
    finally:
        robot.destroy_node()


def test_trajectories_naming_unknown_joints_or_bad_points_are_rejected(ros_context, tmp_path):
    robot = _robot(ros_context, tmp_path, arm_config="iiwa_fixed")
    try:
        Clock(robot)
        q = robot.q.copy()
        robot.on_trajectory(cv.joint_trajectory_to_msg([*robot.movable, "turntable_joint"], [*q, 0.5], 1.0))
        bad = _trajectory(robot.movable, [1.0, 0.5], [q, q])  # times not increasing
        robot.on_trajectory(bad)
        assert robot.trajectories == 0 and robot._motion is None
    finally:
        robot.destroy_node()
    with pytest.raises(cv.ConversionError, match="strictly increasing"):
        cv.msg_to_trajectory_points(bad)
    mixed = _trajectory(["a"], [0.5, 1.0], [[0.0], [1.0]], [[0.0], [0.0]])
    mixed.points[0].velocities = []
    with pytest.raises(cv.ConversionError, match="every point or at none"):
        cv.msg_to_trajectory_points(mixed)


def test_a_placement_turns_the_object_and_is_acknowledged_with_the_requests_header(ros_context, tmp_path):
    robot = _robot(ros_context, tmp_path, arm_config="iiwa_fixed")
    sent: list = []
    robot.pub_placed.publish = sent.append  # what the robot acknowledges
    try:
        header = cv.make_header(123_456_789)
        robot.on_place(cv.ResetRequest("B1", np.array([30.0]), 7, header, object_yaw_deg=25.0).to_msg())
        robot.on_place(cv.ResetRequest("A2", np.array([30.0]), 8, cv.make_header(5)).to_msg())  # no yaw: 0
        robot.on_place(cv.ResetRequest("Z9", np.array([30.0]), 9, cv.make_header(6)).to_msg())  # unknown: refused
        acks = [cv.Placement.from_msg(m) for m in sent]
        assert [(a.object, a.yaw_deg, cv.stamp_to_ns(a.header)) for a in acks] == [("B1", 25.0, 123_456_789),
                                                                                    ("A2", 0.0, 5)]
        assert robot.scene.stage.current == "A2" and robot.scene.stage.yaw_deg == 0.0 and robot.placements == 2
    finally:
        robot.destroy_node()
