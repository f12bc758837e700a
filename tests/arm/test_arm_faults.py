"""The viewpoint driver's faults, node level: each error on ``avr/errors`` names what is wrong and what to do.

A driver (the cups capture settings: 64 x 64, 30 degrees, radius 0.4 m, 1-D at 20 degrees) gets one reset request;
on the other side avr_sim's stand-in robot (``execute:=false``: a stuck controller; ``camera_rate_hz:=0``: a
silent camera) or fakes (joint states outside the URDF's limits, a camera whose frames are stamped before the arm
settled, an ideal controller that jumps to each trajectory's goal). An unreachable view (radius 0.6 m, beyond the
reachability map's 0.45 m; outside the reachable sector of the arm without a turntable) is captured from the
nearest reachable viewpoint: logged, and the capture's camera pose is where the camera went. The moves of the arm
without a turntable (``iiwa_fixed``): an obstacle from the configuration in the way is gone around (every
commanded trajectory replayed between its points touches nothing), no safe view at all is an error and nothing is
sent, a joint on its limit still moves, a dry run previews and commands nothing, and in simulation the driver
places the object (its yaw) and reports the poses in the object frame.
"""
from __future__ import annotations

import time

import numpy as np
import pytest
import yaml
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState
from trajectory_msgs.msg import JointTrajectory

from avr_interfaces import conversions as cv
from avr_interfaces import frames, topics
from avr_interfaces.convert.markers import TRAJECTORY
from avr_interfaces.convert.trajectory import PinholeCamera, camera_info_to_msg, msg_to_joint_trajectory
from avr_interfaces.convert.trajectory_points import msg_to_trajectory_points
from avr_nodes.core.arm_config import arm_config_file, load_arm_config
from avr_nodes.core.collision import CollisionChecker
from avr_nodes.core.kinematics import ArmKinematics
from avr_nodes.nodes.viewpoint_driver import ViewpointDriverNode
from support.nodes_harness import spinning

pytestmark = [pytest.mark.ros]

CAPTURE = dict(dims=1, width=64, height=64, fov_deg=30.0, radius=0.4, fixed_elevation_deg=20.0,
               elevation_min_deg=10.0, elevation_max_deg=80.0)
FAST = {"time_scale": 0.05, "joint_state_rate_hz": 100.0, "camera_rate_hz": 50.0, "joint_noise_sigma_rad": 0.0,
        "width": 64, "height": 64}


class Probe(Node):
    """Sends the reset request; keeps the driver's errors, captures, markers, previews, allowed moves and
    placements."""

    def __init__(self, **kw):
        super().__init__("fault_probe", **kw)
        self.errors: list[cv.NodeError] = []
        self.images: list[Image] = []
        self.poses: list[object] = []
        self.previews: list[JointTrajectory] = []
        self.markers: list[object] = []
        self.allowed: list[cv.AllowedMoves] = []
        self.placed: list[cv.ResetRequest] = []
        self.pub = topics.create_publisher(self, topics.SIM_RESET)
        self.subs = [topics.create_subscription(self, topics.ERRORS, lambda m: self.errors.append(cv.NodeError.from_msg(m))),
                     topics.create_subscription(self, topics.IMAGE, self.on_image),
                     topics.create_subscription(self, topics.CAMERA_POSE, self.poses.append),
                     topics.create_subscription(self, topics.TRAJECTORY_PREVIEW, self.previews.append),
                     topics.create_subscription(self, topics.MARKERS, self.markers.append),
                     topics.create_subscription(self, topics.ALLOWED_MOVES,
                                                lambda m: self.allowed.append(cv.AllowedMoves.from_msg(m))),
                     topics.create_subscription(self, topics.SIM_PLACE,
                                                lambda m: self.placed.append(cv.ResetRequest.from_msg(m)))]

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
    """Joint states that jump to each trajectory's goal (an ideal controller); keeps the trajectories."""

    def __init__(self, names, positions, **kw):
        super().__init__(names, positions, **kw)
        self.trajectories: list[JointTrajectory] = []
        self.sub = self.create_subscription(JointTrajectory, topics.JOINT_TRAJECTORY.name, self.on_trajectory, 10)

    def on_trajectory(self, msg):
        self.trajectories.append(msg)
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


def _run(ctx, nodes, driver, pose_deg=(30.0,), image_readers=0, also=None):
    """One reset request; waits for an error or an image, then (``also``: a predicate of the probe) for that too."""
    probe = Probe(context=ctx)
    with spinning(ctx, [*nodes, driver, probe]):
        deadline = time.monotonic() + 30.0
        while probe.pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(0.3)  # a few joint states reach the driver first (its starting point)
        probe.reset(pose_deg, image_readers)
        probe.wait()
        deadline = time.monotonic() + 5.0
        while also is not None and not also(probe) and time.monotonic() < deadline:
            time.sleep(0.02)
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


# ---------------------------------------------------------------------- the arm without a turntable (iiwa_fixed)
IIWA = "iiwa_fixed"


def _iiwa_config(tmp_path, obstacles=(), **ik):
    """The shipped iiwa configuration with ``obstacles`` in its planning scene (and ``ik`` settings)."""
    raw = yaml.safe_load(arm_config_file(IIWA).read_text())
    raw["planning_scene"]["obstacles"] = list(obstacles)
    raw["ik"] = {**raw["ik"], **ik}
    path = tmp_path / "iiwa_test.yaml"
    path.write_text(yaml.safe_dump(raw))
    return str(path)


def _camera(ctx):
    return LateCamera(late_s=0.0, context=ctx)  # frames stamped now


def _dense(points: np.ndarray, step: float = 0.005) -> np.ndarray:
    out = [points[0]]
    for a, b in zip(points[:-1], points[1:]):
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / step)))
        out += [a + (b - a) * t for t in np.arange(1, n + 1) / n]
    return np.array(out)


def _replay_contacts(config_file: str, start: np.ndarray, trajectories) -> list[str]:
    """Every commanded trajectory from the state before it through its points (straight chords, 5 mrad apart)
    against the configuration's planning scene: the contacts of the first touching sample, [] when none does."""
    kin = ArmKinematics(load_arm_config(config_file))
    checker = CollisionChecker(kin, kin.config.planning_scene)
    before = np.asarray(start, np.float64)
    for msg in trajectories:
        pts = msg_to_trajectory_points(msg)
        order = [pts.joint_names.index(n) for n in kin.config.arm_joints]
        rows = np.vstack([before, pts.positions[:, order]])
        for q in _dense(rows):
            hit = checker.contacts(q)
            if hit:
                return hit
        before = rows[-1]
    return []


def _assert_full_points(msg: JointTrajectory, n: int) -> None:
    assert len(msg.points) > 2
    for pt in msg.points:
        assert len(pt.positions) == len(pt.velocities) == len(pt.accelerations) == n
    t = [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in msg.points]
    assert t[0] == 0.0 and all(b > a for a, b in zip(t, t[1:]))


def _cell_azimuth(pose_msg) -> float:
    return float(cv.pose_msg_to_viewpoint(pose_msg, 1)[0])


def test_without_a_turntable_a_view_outside_the_sector_goes_to_the_nearest_allowed_one(ros_context, capfd):
    """A real cell (no placement, yaw 0): the requested start pose 300 degrees is the cell view, outside the iiwa's
    sector [130, 230]: the camera goes to 230, logged, reported; the allowed moves of the capture come with it."""
    driver = _driver(ros_context, arm_config=IIWA)
    assert driver.names == tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 8))
    arm = FollowingArm(driver.names, driver.arm.home_q, context=ros_context)
    probe = _run(ros_context, [arm, _camera(ros_context)], driver, pose_deg=(300.0,), also=lambda p: p.allowed)
    assert not probe.errors, [e.message for e in probe.errors]
    assert len(probe.images) == 1 and _cell_azimuth(probe.poses[0]) == pytest.approx(230.0, abs=0.5)
    assert len(arm.trajectories) == 1
    _assert_full_points(arm.trajectories[0], 7)
    stamp = cv.stamp_to_ns(probe.images[0].header)
    sets = [a for a in probe.allowed if cv.stamp_to_ns(a.header) == stamp]
    assert len(sets) == 1 and sets[0].azimuth_deg == [(-100.0, 0.0)]  # from 230: back to 130, nothing beyond
    log = capfd.readouterr().err
    assert "viewpoint (300.00, 20.00) deg at 0.4 m is not reachable: outside the arm's reachable views" in log
    assert "the nearest allowed view (230.00, 20.00) deg instead" in log
    assert "going to the nearest reachable viewpoint (230.00, 20.00) deg at 0.400 m" in log


def test_in_simulation_the_driver_places_the_object_at_a_yaw_the_arm_reaches(ros_context):
    """place_objects: the requested object-frame start pose 30 degrees is put at the home view (cell azimuth 180)
    by turning the object 150 degrees; the capture's pose is in the object frame (30), the allowed moves are the
    sector's from the home view."""
    driver = _driver(ros_context, arm_config=IIWA, place_objects=True)
    arm = FollowingArm(driver.names, driver.arm.home_q, context=ros_context)
    probe = _run(ros_context, [arm, _camera(ros_context)], driver, pose_deg=(30.0,),
                 also=lambda p: p.allowed and p.placed)
    assert not probe.errors, [e.message for e in probe.errors]
    assert len(probe.placed) == 1
    placed = probe.placed[0]
    assert placed.object == "A1" and placed.object_yaw_deg == pytest.approx(150.0)
    assert np.allclose(placed.pose_deg, [30.0]) and placed.header.stamp == probe.images[0].header.stamp
    assert _cell_azimuth(probe.poses[0]) == pytest.approx(30.0, abs=0.5)
    assert probe.allowed[-1].azimuth_deg == [(-50.0, 50.0)]


def test_an_obstacle_from_the_config_in_the_way_is_gone_around_never_sent_through(ros_context, tmp_path):
    """A post where the camera would pass halfway along the straight joint path from home to the start view: the
    commanded trajectory goes around it (or to the nearest view with a safe path), and replayed between its
    points it touches nothing."""
    kin = ArmKinematics(load_arm_config(IIWA))
    goal = kin.reach(150.0, 20.0, 0.4, 0.0, kin.home_q, CollisionChecker(kin, kin.config.planning_scene).contacts).q
    mid, _ = kin.camera_pose((kin.home_q + goal) / 2)
    config = _iiwa_config(tmp_path, [{"name": "post", "shape": "sphere", "radius": 0.04, "xyz": mid.tolist()}])
    blocked = CollisionChecker(kin, load_arm_config(config).planning_scene)
    assert "camera - post" in blocked.path_contacts(kin.home_q, goal)  # the straight path would touch it
    driver = _driver(ros_context, arm_config=config, settle_timeout_s=5.0)
    arm = FollowingArm(driver.names, kin.home_q, context=ros_context)
    probe = _run(ros_context, [arm, _camera(ros_context)], driver, pose_deg=(150.0,))
    assert not probe.errors, [e.message for e in probe.errors]
    assert len(probe.images) == 1 and len(arm.trajectories) == 1
    _assert_full_points(arm.trajectories[0], 7)
    assert _replay_contacts(config, kin.home_q, arm.trajectories) == []
    assert abs(_cell_azimuth(probe.poses[0]) - 150.0) <= 30.0


def test_no_safe_view_is_an_error_naming_the_cause_and_nothing_is_sent(ros_context, tmp_path):
    """A slab through every camera position at the scenario's elevation (20 degrees, 1-D): no safe view near the
    request, so the request gets an error naming the contacts, and no trajectory goes to the arm."""
    config = _iiwa_config(tmp_path, [{"name": "slab", "shape": "box", "size": [0.85, 1.2, 0.08],
                                      "xyz": [-0.325, 0.0, 0.19]}], fallback_views=4, restarts=6)
    driver = _driver(ros_context, arm_config=config)
    arm = FollowingArm(driver.names, driver.arm.home_q, context=ros_context)
    text = _only_error(_run(ros_context, [arm, _camera(ros_context)], driver, pose_deg=(180.0,)))
    assert "no safe move to viewpoint (180.00, 20.00) deg at 0.4 m, nothing sent: " in text
    assert "without a contact" in text and "slab" in text and "nor does it reach any of the 4 nearest views" in text
    assert arm.trajectories == [] and driver.pending is None


def test_a_reset_from_a_start_in_collision_names_the_contact(ros_context, tmp_path):
    """The arm reports a configuration that touches an obstacle of the configuration: no move is planned from it."""
    kin = ArmKinematics(load_arm_config(IIWA))
    cam, _ = kin.camera_pose(kin.home_q)
    config = _iiwa_config(tmp_path, [{"name": "lamp", "shape": "sphere", "radius": 0.03, "xyz": cam.tolist()}])
    driver = _driver(ros_context, arm_config=config)
    arm = FollowingArm(driver.names, kin.home_q, context=ros_context)
    text = _only_error(_run(ros_context, [arm, _camera(ros_context)], driver, pose_deg=(150.0,)))
    assert "nothing sent: the arm's measured start touches camera - lamp" in text and "move it clear by hand" in text
    assert arm.trajectories == []


def test_a_joint_on_its_limit_still_moves_inside_the_limits(ros_context):
    """The arm reports the flange roll exactly on its limit: the move starts there, every point inside the limits."""
    driver = _driver(ros_context, arm_config=IIWA)
    start = driver.arm.home_q.copy()
    start[6] = driver.arm.upper[6]
    arm = FollowingArm(driver.names, start, context=ros_context)
    probe = _run(ros_context, [arm, _camera(ros_context)], driver, pose_deg=(200.0,))
    assert not probe.errors, [e.message for e in probe.errors]
    assert len(probe.images) == 1 and len(arm.trajectories) == 1
    pts = msg_to_trajectory_points(arm.trajectories[0])
    assert np.allclose(pts.positions[0], start)
    assert np.all(pts.positions >= driver.arm.lower - 1e-9) and np.all(pts.positions <= driver.arm.upper + 1e-9)
    assert _cell_azimuth(probe.poses[0]) == pytest.approx(200.0, abs=0.5)


def test_a_dry_run_previews_the_planned_move_and_commands_nothing(ros_context, capfd):
    driver = _driver(ros_context, arm_config=IIWA, dry_run=True)
    arm = FollowingArm(driver.names, driver.arm.home_q, context=ros_context)
    probe = _run(ros_context, [arm, _camera(ros_context)], driver, pose_deg=(150.0,),
                 also=lambda p: p.previews and p.markers)
    text = _only_error(probe)
    assert "dry run: the move to viewpoint (150.00, 20.00) deg was planned (straight, " in text
    assert "published on 'avr/trajectory_preview' and 'avr/markers'; the arm was not commanded, so there is no " \
           "capture (parameter dry_run)" in text
    assert arm.trajectories == []  # nothing commanded
    assert len(probe.previews) == 1
    _assert_full_points(probe.previews[0], 7)
    pts = msg_to_trajectory_points(probe.previews[0])
    assert np.allclose(pts.positions[0], driver.arm.home_q, atol=1e-9)
    line = [m for arr in probe.markers for m in arr.markers if m.id == TRAJECTORY]
    assert line and len(line[-1].points) == len(probe.previews[0].points)
    end = line[-1].points[-1]  # the camera's last position along the preview: the start view, object frame
    assert np.degrees(np.arctan2(end.y, end.x)) % 360 == pytest.approx(150.0, abs=0.5)
    assert "dry run: the move to viewpoint (150.00, 20.00)" in capfd.readouterr().err


def test_a_turntable_cell_keeps_the_scenarios_view_limits_and_publishes_the_allowed_moves(ros_context, capfd):
    """Scenario view limits (azimuths 0-90) with the Panda and its turntable: a start pose outside goes to the
    nearest allowed one, and the capture's allowed moves come with it (as the simulator's)."""
    driver = _driver(ros_context, {"view_azimuth_sectors": [0.0, 90.0], "view_elevation_band": [0.0, 90.0]})
    arm = FollowingArm(driver.names, np.append(driver.arm.home_q, 0.0), context=ros_context)
    probe = _run(ros_context, [arm, _camera(ros_context)], driver, pose_deg=(120.0,), also=lambda p: p.allowed)
    assert not probe.errors, [e.message for e in probe.errors]
    assert _cell_azimuth(probe.poses[0]) == pytest.approx(90.0, abs=0.5)
    assert probe.allowed[-1].azimuth_deg == [(-90.0, 0.0)]
    assert "viewpoint [120.0] deg is outside the scenario's view limits: the nearest allowed [90.0] deg" in \
        capfd.readouterr().err
