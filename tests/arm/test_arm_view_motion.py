"""core.viewpoint_motion: the driver's moves from the measured joints to a viewpoint, collision-free and timed
(an obstacle in the way, a joint on its limit, the speed scale, the turntable timed alongside). ROS-free."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from avr_nodes.core.arm_config import arm_config_file, load_arm_config
from avr_nodes.core.collision import CollisionChecker
from avr_nodes.core.kinematics import ArmKinematics, spherical_offset
from avr_nodes.core.motion import JointTrajectoryPlan, NoSafePath
from avr_nodes.core.viewpoint_motion import QUINTIC_PEAK, ViewMotion, camera_path, with_turntable

pytest.importorskip("pybullet_data")


@pytest.fixture(scope="module")
def iiwa():
    kin = ArmKinematics(load_arm_config("iiwa_fixed"))
    return kin, ViewMotion(kin)


@pytest.fixture(scope="module")
def panda():
    kin = ArmKinematics(load_arm_config("panda_turntable"))
    return kin, ViewMotion(kin)


def dense(plan: JointTrajectoryPlan, step: float = 0.005) -> np.ndarray:
    """The trajectory's points with the straight chords between them cut every ``step`` rad."""
    out = [plan.positions[0]]
    for a, b in zip(plan.positions[:-1], plan.positions[1:]):
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / step)))
        out += [a + (b - a) * t for t in np.arange(1, n + 1) / n]
    return np.array(out)


def assert_safe(kin: ArmKinematics, checker: CollisionChecker, plan: JointTrajectoryPlan) -> None:
    n = len(kin.config.arm_joints)
    pts = dense(plan)[:, :n]
    hits = [checker.contacts(q) for q in pts]
    assert not any(hits), next(h for h in hits if h)
    assert np.all(pts >= kin.lower - 1e-9) and np.all(pts <= kin.upper + 1e-9)


def assert_timed(plan: JointTrajectoryPlan, vmax: np.ndarray, amax: np.ndarray) -> None:
    assert len(plan.times) > 2 and plan.times[0] == 0.0 and np.all(np.diff(plan.times) > 0)
    assert plan.positions.shape == plan.velocities.shape == plan.accelerations.shape == (len(plan.times), vmax.size)
    assert np.all(np.abs(plan.velocities) <= vmax * 1.001 + 1e-9)
    assert np.all(np.abs(plan.accelerations) <= amax * 1.001 + 1e-9)
    assert np.allclose(plan.velocities[[0, -1]], 0.0) and np.allclose(plan.accelerations[[0, -1]], 0.0)


def _config_with(tmp_path: Path, obstacles: list[dict], name: str = "iiwa_fixed") -> Path:
    raw = yaml.safe_load(arm_config_file(name).read_text())
    raw["planning_scene"]["obstacles"] = obstacles
    path = tmp_path / "arm.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_a_free_move_is_the_straight_path_timed_within_the_limits(iiwa):
    kin, vm = iiwa
    m = vm.move(150.0, 20.0, 0.4, 0.0, kin.home_q, kin.home_q)
    assert m.plan.method == "straight" and m.note == ""
    assert m.plan.joint_names == kin.config.joint_names
    assert np.allclose(m.plan.positions[0], kin.home_q) and np.allclose(m.plan.positions[-1], m.reach.q)
    assert_timed(m.plan, vm.planner.velocity_limits, vm.planner.acceleration_limits)
    assert_safe(kin, vm.checker, m.plan)
    assert m.reach.reached[:2] == pytest.approx((150.0, 20.0), abs=0.1)


def test_speed_scale_slows_the_move_to_that_fraction_of_the_limits(iiwa):
    kin, vm = iiwa
    slow = ViewMotion(kin, speed_scale=0.25)
    assert np.allclose(slow.planner.velocity_limits, 0.25 * vm.planner.velocity_limits)
    assert np.allclose(slow.planner.acceleration_limits, 0.25 * vm.planner.acceleration_limits)
    fast = vm.move(150.0, 20.0, 0.4, 0.0, kin.home_q, kin.home_q)
    m = slow.move(150.0, 20.0, 0.4, 0.0, kin.home_q, kin.home_q)
    assert_timed(m.plan, slow.planner.velocity_limits, slow.planner.acceleration_limits)
    assert m.plan.duration > 2.0 * fast.plan.duration
    assert np.allclose(m.plan.positions[-1], fast.plan.positions[-1])
    with pytest.raises(ValueError, match="speed_scale must be a fraction in"):
        ViewMotion(kin, speed_scale=0.0)


def test_an_obstacle_from_the_config_in_the_way_is_gone_around_never_touched(iiwa, tmp_path):
    """A post where the camera passes halfway along the straight joint path: the move goes around it (or to the
    nearest view with a safe path); no point and no chord of the trajectory touches it."""
    kin0, vm0 = iiwa
    goal = vm0.move(150.0, 20.0, 0.4, 0.0, kin0.home_q, kin0.home_q).reach.q
    mid, _ = kin0.camera_pose((kin0.home_q + goal) / 2)
    kin = ArmKinematics(load_arm_config(_config_with(tmp_path, [
        {"name": "post", "shape": "sphere", "radius": 0.04, "xyz": mid.tolist()}])))
    vm = ViewMotion(kin)
    assert vm.checker.path_contacts(kin.home_q, goal) and not vm.checker.contacts(goal)
    m = vm.move(150.0, 20.0, 0.4, 0.0, kin.home_q, kin.home_q)
    assert m.plan.method == "rrtconnect" or "no safe path" in m.blocked
    assert len(m.plan.waypoints) > 2 or m.blocked
    assert_timed(m.plan, vm.planner.velocity_limits, vm.planner.acceleration_limits)
    assert_safe(kin, vm.checker, m.plan)


class RefusingPlanner:
    """The planner, except that it finds no path to goals within 1e-6 rad of one refused configuration (as when
    RRT-Connect runs out of its budget): the deterministic stand-in of a goal without a safe path."""

    def __init__(self, planner, refused: np.ndarray) -> None:
        self.planner, self.refused, self.asked = planner, refused, []

    def plan(self, q_from, q_to):
        self.asked.append(np.array(q_to))
        if np.max(np.abs(q_to - self.refused)) < 1e-6:
            raise NoSafePath("no collision-free path found within the planning budget of 1 s; the straight path "
                             "touches camera - post")
        return self.planner.plan(q_from, q_to)


def test_a_goal_with_no_safe_path_is_replaced_by_the_nearest_view_with_one(iiwa):
    """A goal without a safe path: the nearest view with one is taken (at the same elevation, 1-D), and
    ``blocked`` says why; with no such view at all NoSafePath names the first refusal."""
    kin, _ = iiwa
    vm = ViewMotion(kin)
    goal = vm.move(150.0, 20.0, 0.4, 0.0, kin.home_q, kin.home_q).reach.q
    vm.planner = RefusingPlanner(vm.planner, goal)
    m = vm.move(150.0, 20.0, 0.4, 0.0, kin.home_q, kin.home_q, vary_elevation=False)
    assert m.blocked.startswith("no safe path to the view (150.00, 20.00) deg (workcell): no collision-free path")
    assert "camera - post" in m.blocked and "; the nearest view reached (" in m.blocked
    assert abs(m.reach.reached[1] - 20.0) < 0.1 and 0.0 < abs(m.reach.reached[0] - 150.0) <= 10.0
    assert not np.allclose(m.plan.positions[-1], goal) and np.allclose(m.plan.positions[-1], m.reach.q)
    assert_safe(kin, vm.checker, m.plan)

    class Nothing(RefusingPlanner):
        def plan(self, q_from, q_to):
            raise NoSafePath("the straight path touches camera - post")

    vm.planner = Nothing(vm.planner, goal)
    with pytest.raises(NoSafePath, match=r"no safe path to the view .*camera - post; nor to any of the 12 nearest"):
        vm.move(150.0, 20.0, 0.4, 0.0, kin.home_q, kin.home_q, vary_elevation=False)


def test_a_start_in_collision_or_outside_the_limits_is_named_and_nothing_planned(iiwa, tmp_path):
    kin0, _ = iiwa
    cam, _ = kin0.camera_pose(kin0.home_q)
    kin = ArmKinematics(load_arm_config(_config_with(tmp_path, [
        {"name": "lamp", "shape": "sphere", "radius": 0.03, "xyz": cam.tolist()}])))
    vm = ViewMotion(kin)
    with pytest.raises(NoSafePath, match=r"measured start touches camera - lamp.*move it clear by hand"):
        vm.move(150.0, 20.0, 0.4, 0.0, kin.home_q, kin.home_q)
    q = kin0.home_q.copy()
    q[1] = kin0.upper[1] + 0.05
    with pytest.raises(NoSafePath, match="measured start is outside its joint limits: lbr_iiwa_joint_2 at"):
        ViewMotion(kin0).move(150.0, 20.0, 0.4, 0.0, kin0.home_q, q)


def test_a_joint_on_its_limit_at_the_start_plans_inside_the_limits(iiwa):
    kin, vm = iiwa
    q = kin.home_q.copy()
    q[6] = kin.upper[6]  # the flange roll exactly on its limit
    m = vm.move(200.0, 30.0, 0.4, 0.0, kin.home_q, q)
    assert np.allclose(m.plan.positions[0], q)
    assert_timed(m.plan, vm.planner.velocity_limits, vm.planner.acceleration_limits)
    assert_safe(kin, vm.checker, m.plan)


def test_the_turntable_is_timed_alongside_within_its_velocity_the_short_way(panda):
    kin, vm = panda
    start = np.append(kin.home_q, np.radians(170.0))
    m = vm.move(300.0, 20.0, 0.4, 0.0, kin.home_q, start)  # outside the sector: the turntable turns
    plan = m.plan
    assert plan.joint_names == kin.config.joint_names and plan.positions.shape[1] == 8
    table = plan.positions[:, -1]
    d = np.arctan2(np.sin(m.reach.turntable_rad - start[-1]), np.cos(m.reach.turntable_rad - start[-1]))
    assert table[0] == pytest.approx(start[-1]) and table[-1] == pytest.approx(start[-1] + d)
    assert np.all(np.abs(plan.velocities[:, -1]) <= vm.turntable_velocity * 1.001)
    assert plan.duration >= QUINTIC_PEAK * abs(d) / vm.turntable_velocity - 1e-9
    assert np.all(np.diff(table) * np.sign(d) >= -1e-12)  # monotonic: one way round
    assert_timed(plan, np.append(vm.planner.velocity_limits, vm.turntable_velocity),
                 np.append(vm.planner.acceleration_limits, np.inf))
    assert_safe(kin, vm.checker, plan)


def test_with_turntable_stretches_a_quick_arm_move_and_times_a_turntable_alone():
    names = ("a", "b")
    quick = JointTrajectoryPlan(names, np.array([0.0, 0.5, 1.0]), np.array([[0, 0], [0.5, 0.5], [1, 1.0]]),
                                np.array([[0, 0], [2, 2], [0, 0.0]]), np.array([[0, 0], [0, 0], [0, 0.0]]),
                                "straight", np.array([[0, 0], [1, 1.0]]))
    out = with_turntable(quick, "t", 0.0, np.pi / 2, 0.5)
    k = QUINTIC_PEAK * (np.pi / 2) / 0.5
    assert out.duration == pytest.approx(k) and np.allclose(out.velocities[:, :2], quick.velocities / k)
    assert np.abs(out.velocities[:, 2]).max() <= 0.5 + 1e-9
    rest = JointTrajectoryPlan(names, np.zeros(1), np.array([[1.0, 2.0]]), np.zeros((1, 2)), np.zeros((1, 2)),
                               "straight", np.array([[1.0, 2.0]]))
    out = with_turntable(rest, "t", 3.0, -3.0, 1.0)  # the short way: through pi, +0.28 rad
    assert len(out.times) > 2 and np.allclose(out.positions[:, :2], [1.0, 2.0])
    assert out.positions[-1, 2] == pytest.approx(3.0 + (2 * np.pi - 6.0))


def test_the_camera_path_ends_where_the_camera_goes_in_the_object_frame(iiwa, panda):
    kin, vm = iiwa
    m = vm.move(150.0, 20.0, 0.4, 0.0, kin.home_q, kin.home_q)
    path = camera_path(kin, m.plan.positions, object_yaw_deg=30.0)
    assert path.shape == (len(m.plan.times), 3)
    assert np.allclose(path[-1], spherical_offset(120.0, 20.0, 0.4), atol=0.005)  # cell 150 - yaw 30
    kin, vm = panda
    m = vm.move(300.0, 20.0, 0.4, 0.0, kin.home_q, np.append(kin.home_q, 0.0))
    assert np.allclose(camera_path(kin, m.plan.positions)[-1], spherical_offset(300.0, 20.0, 0.4), atol=0.005)
