"""The viewpoint driver's faults, node level: each error on ``avr/errors`` names what is wrong and what to do.

A driver (the cups capture settings: 64 x 64, 30 degrees, radius 0.4 m, 1-D at 20 degrees) gets one reset request;
on the other side avr_sim's stand-in robot (``execute:=false``: a stuck controller; ``camera_rate_hz:=0``: a
silent camera) or fakes (joint states outside the URDF's limits, a camera whose frames are stamped before the arm
settled). An unreachable view (radius 0.6 m, beyond the reachability map's 0.45 m) is captured from the nearest
reachable viewpoint: logged, and the capture's camera pose is where the camera went.
"""
from __future__ import annotations

import time

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState

from avr_interfaces import conversions as cv
from avr_interfaces import frames, topics
from avr_interfaces.convert.trajectory import PinholeCamera, camera_info_to_msg
from avr_nodes.nodes.viewpoint_driver import ViewpointDriverNode
from support.nodes_harness import spinning

pytestmark = [pytest.mark.ros]

CAPTURE = dict(dims=1, width=64, height=64, fov_deg=30.0, radius=0.4, fixed_elevation_deg=20.0,
               elevation_min_deg=10.0, elevation_max_deg=80.0)
FAST = {"time_scale": 0.05, "joint_state_rate_hz": 100.0, "camera_rate_hz": 50.0, "joint_noise_sigma_rad": 0.0,
        "width": 64, "height": 64}


class Probe(Node):
    """Sends the reset request; keeps the driver's errors, captures and markers."""

    def __init__(self, **kw):
        super().__init__("fault_probe", **kw)
        self.errors: list[cv.NodeError] = []
        self.images: list[Image] = []
        self.poses: list[object] = []
        self.pub = topics.create_publisher(self, topics.SIM_RESET)
        self.subs = [topics.create_subscription(self, topics.ERRORS, lambda m: self.errors.append(cv.NodeError.from_msg(m))),
                     topics.create_subscription(self, topics.IMAGE, self.on_image),
                     topics.create_subscription(self, topics.CAMERA_POSE, self.poses.append)]

    def reset(self, pose_deg=(30.0,), image_readers=0) -> None:
        self.reset_at = time.monotonic()
        stamp = self.get_clock().now().nanoseconds
        self.pub.publish(cv.ResetRequest("A1", np.asarray(pose_deg), 0, cv.make_header(stamp, frames.OBJECT),
                                         image_readers).to_msg())
        self.images_at: list[float] = []

    def on_image(self, msg) -> None:
        self.images.append(msg)
        self.images_at.append(time.monotonic())

    def wait(self, timeout=60.0) -> None:
        deadline = time.monotonic() + timeout
        while not (self.errors or self.images) and time.monotonic() < deadline:
            time.sleep(0.02)


class FakeJoints(Node):
    """Publishes fixed joint states (the driver's joint names) at 50 Hz."""

    def __init__(self, names, positions, **kw):
        super().__init__("fake_arm", **kw)
        self.names, self.q = list(names), np.asarray(positions, np.float64)
        self.pub = self.create_publisher(JointState, topics.ROBOT_JOINT_STATES.name, 10)
        self.timer = self.create_timer(0.02, self.tick)

    def tick(self):
        now = self.get_clock().now().nanoseconds
        self.pub.publish(cv.joint_state_to_msg(self.names, self.q, cv.make_header(now, frames.BASE)))


class FollowingArm(FakeJoints):
    """Joint states that jump to each trajectory's goal (an ideal controller)."""

    def __init__(self, names, positions, **kw):
        super().__init__(names, positions, **kw)
        from trajectory_msgs.msg import JointTrajectory

        self.sub = self.create_subscription(JointTrajectory, topics.JOINT_TRAJECTORY.name, self.on_trajectory, 10)

    def on_trajectory(self, msg):
        from avr_interfaces.convert.trajectory import msg_to_joint_trajectory

        names, goal, _ = msg_to_joint_trajectory(msg)
        self.q = np.array([goal[names.index(n)] for n in self.names])


class LateCamera(Node):
    """A camera whose frames carry stamps ``late_s`` (10 s) old (another clock, or stamped at the wrong time)."""

    def __init__(self, late_s: float = 10.0, **kw):
        super().__init__("late_camera", **kw)
        self.late_ns = int(late_s * 1e9)
        self.cam = PinholeCamera.from_fov(64, 64, 30.0)
        self.pub_image = self.create_publisher(Image, topics.CAMERA_IMAGE.name, qos_profile_sensor_data)
        self.pub_info = self.create_publisher(CameraInfo, topics.CAMERA_INFO.name, qos_profile_sensor_data)
        self.timer = self.create_timer(0.03, self.tick)

    def tick(self):
        header = cv.make_header(self.get_clock().now().nanoseconds - self.late_ns, frames.CAMERA_OPTICAL)
        self.pub_info.publish(camera_info_to_msg(self.cam, header, frames.CAMERA_OPTICAL))
        self.pub_image.publish(cv.image_to_msg(np.full((64, 64), 128, np.uint8), header))


def _driver(ctx, capture=None, **params):
    over = [Parameter(k, value=v) for k, v in {"settle_timeout_s": 1.0, "image_timeout_s": 1.0, **params}.items()]
    return ViewpointDriverNode(dict(CAPTURE, **(capture or {})), context=ctx, parameter_overrides=over)


def _robot(ctx, **params):
    pytest.importorskip("pybullet")
    from avr_sim.robot_node import RobotNode

    return RobotNode({**FAST, **params}, context=ctx)


def _run(ctx, nodes, driver, pose_deg=(30.0,), image_readers=0):
    probe = Probe(context=ctx)
    with spinning(ctx, [*nodes, driver, probe]):
        deadline = time.monotonic() + 30.0
        while probe.pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(0.3)  # a few joint states reach the driver first (its starting point)
        probe.reset(pose_deg, image_readers)
        probe.wait()
    return probe


def _only_error(probe) -> str:
    assert not probe.images, "the driver published a capture instead of an error"
    assert len(probe.errors) == 1, [e.message for e in probe.errors]
    err = probe.errors[0]
    assert err.node == "viewpoint_driver" and err.message.startswith("viewpoint_driver (stamp ")
    return err.message


@pytest.mark.sim
def test_a_trajectory_not_executed_times_out_naming_joints_tolerance_and_time(ros_context):
    robot, driver = _robot(ros_context, execute=False), _driver(ros_context)
    try:
        text = _only_error(_run(ros_context, [robot], driver))
    finally:
        robot.destroy_node()
    assert "the trajectory was not executed" in text
    assert "panda_joint1" in text and "turntable_joint" in text  # the joints
    assert "within 0.01 rad of" in text and " s (last measured " in text  # the tolerance, the time, the state
    assert "is the arm's controller running and listening on 'arm_controller/joint_trajectory'" in text
    assert "settle_timeout_s" in text
    assert robot.trajectories == 1  # it was sent


def test_joint_states_outside_the_limits_are_an_error(ros_context):
    driver = _driver(ros_context)
    q = np.append(driver.arm.home_q, 0.0)
    q[3] = 1.0  # panda_joint4's URDF limits are [-3.1416, 0.0000]
    arm = FakeJoints(driver.names, q, context=ros_context)
    text = _only_error(_run(ros_context, [arm], driver))
    assert "the arm reports joints outside their limits: panda_joint4 at 1.0000 rad outside [-3.1416, 0.0000]" in text
    assert "check the controller and the URDF's limits" in text and "panda.urdf" in text


@pytest.mark.sim
def test_an_unreachable_view_goes_to_the_nearest_reachable_one_logged_and_in_the_pose(ros_context, capfd):
    robot, driver = _robot(ros_context), _driver(ros_context, {"radius": 0.6}, settle_timeout_s=10.0,
                                                 image_timeout_s=10.0)
    try:
        probe = _run(ros_context, [robot], driver)
    finally:
        robot.destroy_node()
    assert not probe.errors, [e.message for e in probe.errors]
    assert len(probe.images) == 1 and len(probe.poses) == 1
    p = probe.poses[0].pose.position
    assert abs(float(np.linalg.norm([p.x, p.y, p.z])) - 0.45) < 0.01  # where the camera went: the map's edge
    assert cv.pose_msg_to_viewpoint(probe.poses[0], 1)[0] == pytest.approx(30.0, abs=0.5)
    log = capfd.readouterr().err
    assert "viewpoint (30.00, 20.00) deg at 0.6 m is not reachable: outside the reachability map" in log
    assert "going to the nearest reachable viewpoint (" in log and "at 0.450 m" in log


@pytest.mark.sim
def test_a_silent_camera_is_an_error(ros_context):
    robot, driver = _robot(ros_context, camera_rate_hz=0.0), _driver(ros_context)
    try:
        text = _only_error(_run(ros_context, [robot], driver))
    finally:
        robot.destroy_node()
    assert "the camera is silent: no frame on 'camera/image_raw' within 1 s after the arm settled" in text
    assert "is the camera driver running? (parameter image_timeout_s)" in text


def test_frames_stamped_before_the_arm_settled_are_stale(ros_context):
    driver = _driver(ros_context)
    arm = FollowingArm(driver.names, np.append(driver.arm.home_q, 0.0), context=ros_context)
    text = _only_error(_run(ros_context, [arm, LateCamera(context=ros_context)], driver))
    assert "stale camera frames: " in text and "on 'camera/image_raw' stamped up to" in text
    assert "ms before the arm settled" in text and "none after within 1 s" in text
    assert "does the camera stamp frames with the capture time on the same clock?" in text


@pytest.mark.parametrize("readers", [1, 3])
def test_an_episodes_first_image_waits_for_the_readers_the_planner_counts(ros_context, capfd, readers):
    """ResetRequest.image_readers (as the simulator): with the one reader there (the probe) the image goes at once;
    with 3 counted, frames are held until reader_wait_s after the reset, then it goes anyway, with a warning."""
    driver = _driver(ros_context, reader_wait_s=0.8)
    arm = FollowingArm(driver.names, np.append(driver.arm.home_q, 0.0), context=ros_context)
    probe = _run(ros_context, [arm, LateCamera(late_s=0.0, context=ros_context)], driver, image_readers=readers)
    assert not probe.errors, [e.message for e in probe.errors]
    assert len(probe.images) == 1
    waited = probe.images_at[0] - probe.reset_at
    log = capfd.readouterr().err
    if readers == 1:
        assert "readers the planner counts" not in log
    else:
        assert waited >= 0.8  # held while fewer readers were matched
        assert "1 of the 3 avr/image readers the planner counts are matched 0.8 s after the reset request" in log
