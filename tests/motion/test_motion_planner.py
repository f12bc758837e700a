"""core.motion on the Panda and the iiwa: the straight path when it is free, RRT-Connect around an obstacle of the
configuration (every point and every chord of the trajectory free), NoSafePath naming the contact or the budget,
the trajectory inside the velocity and acceleration limits and at rest at both ends, same seed same plan."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.collision import CollisionChecker
from avr_nodes.core.motion import JointTrajectoryPlan, MotionPlanner, NoSafePath
from avr_nodes.core.planning_scene import MotionSettings, PlanningSceneConfig

REL = 1e-6  # toppra meets the limits to this relative precision


def _within_limits(plan: JointTrajectoryPlan, planner: MotionPlanner) -> None:
    vmax, amax = planner.velocity_limits, planner.acceleration_limits
    assert np.all(np.diff(plan.times) > 0)
    assert np.all(np.abs(plan.velocities) <= vmax * (1 + REL)), np.max(np.abs(plan.velocities) / vmax)
    assert np.all(np.abs(plan.accelerations) <= amax * (1 + REL)), np.max(np.abs(plan.accelerations) / amax)
    # the positions themselves: no joint covers a chord faster than its limit
    chord_speed = np.abs(np.diff(plan.positions, axis=0)) / np.diff(plan.times)[:, None]
    assert np.all(chord_speed <= vmax * (1 + REL))
    # and the velocities are the positions' derivative: integrating them gives the positions back
    mid = 0.5 * (plan.velocities[1:] + plan.velocities[:-1]) * np.diff(plan.times)[:, None]
    assert np.abs(np.cumsum(mid, axis=0) + plan.positions[0] - plan.positions[1:]).max() < 0.02


def _at_rest_at_both_ends(plan: JointTrajectoryPlan, q_from, q_to) -> None:
    assert plan.times[0] == 0.0 and plan.duration > 0
    assert np.allclose(plan.positions[0], q_from, atol=1e-9) and np.allclose(plan.positions[-1], q_to, atol=1e-9)
    assert np.all(plan.velocities[0] == 0) and np.all(plan.velocities[-1] == 0)


def _config_scene(arm, **extra):
    """A planning scene as the arm configuration gives it, with a small box where the tool passes halfway."""
    qm = (arm.view_a + arm.view_b) / 2
    centre = arm.link_position(qm, arm.config.tool_link)
    raw = {"obstacles": [{"name": "post", "shape": "box", "size": [0.04, 0.04, 0.04],
                          "xyz": [float(v) for v in centre]}], **extra}
    return PlanningSceneConfig.from_mapping(raw, arm.config.source)


def test_a_free_straight_move_is_one_timed_segment(arm):
    planner = MotionPlanner(arm.kinematics, arm.checker, MotionSettings(samples=40))
    plan = planner.plan(arm.view_a, arm.view_b)
    assert plan.method == "straight" and len(plan.waypoints) == 2
    assert plan.joint_names == arm.config.arm_joints and plan.positions.shape == (len(plan.times), 7)
    assert len(plan.times) >= 40
    _at_rest_at_both_ends(plan, arm.view_a, arm.view_b)
    _within_limits(plan, planner)
    # time-optimal for a straight move: the slowest joint's rest-to-rest bang-bang time, within 1 %
    d, v, a = np.abs(arm.view_b - arm.view_a), planner.velocity_limits, planner.acceleration_limits
    slowest = np.max(np.where(d > v ** 2 / a, d / v + v / a, 2 * np.sqrt(d / a)))
    assert slowest <= plan.duration <= 1.01 * slowest
    # every point on the straight segment: the chords are pieces of the checked path
    t = (plan.positions - arm.view_a) @ (arm.view_b - arm.view_a) / np.sum((arm.view_b - arm.view_a) ** 2)
    assert np.allclose(arm.view_a + t[:, None] * (arm.view_b - arm.view_a), plan.positions, atol=1e-9)
    assert np.all(np.diff(t) > 0)


def test_an_obstacle_of_the_configuration_on_the_straight_path_is_gone_around(arm):
    scene = _config_scene(arm)
    checker = CollisionChecker(arm.kinematics, scene)
    assert checker.contacts(arm.view_a) == [] and checker.contacts(arm.view_b) == []
    assert any(c.endswith(" - post") for c in checker.path_contacts(arm.view_a, arm.view_b))
    planner = MotionPlanner(arm.kinematics, checker, MotionSettings(planning_time_s=10.0))
    plan = planner.plan(arm.view_a, arm.view_b)
    assert plan.method == "rrtconnect" and len(plan.waypoints) >= 3
    assert all(checker.contacts(q) == [] for q in plan.positions)
    assert checker.polyline_contacts(plan.positions) == []  # every chord, every check_step_rad
    assert checker.polyline_contacts(plan.waypoints) == []
    _at_rest_at_both_ends(plan, arm.view_a, arm.view_b)
    _within_limits(plan, planner)
    # linear interpolation stops at every waypoint: each is a trajectory point, at rest
    for w in plan.waypoints:
        i = int(np.argmin(np.abs(plan.positions - w).sum(axis=1)))
        assert np.allclose(plan.positions[i], w) and np.all(plan.velocities[i] == 0)


def test_the_spline_through_the_waypoints_is_free_and_within_the_limits(panda):
    checker = CollisionChecker(panda.kinematics, _config_scene(panda))
    planner = MotionPlanner(panda.kinematics, checker, MotionSettings(interpolation="spline", planning_time_s=10.0))
    plan = planner.plan(panda.view_a, panda.view_b)
    assert plan.method == "rrtconnect"
    assert checker.polyline_contacts(plan.positions) == []
    _at_rest_at_both_ends(plan, panda.view_a, panda.view_b)
    _within_limits(plan, planner)
    inner = plan.velocities[1:-1]
    assert np.all(np.abs(inner).max(axis=1) > 0)  # no stop on the way (the linear mode's stops)


def test_same_seed_same_plan(panda):
    checker = CollisionChecker(panda.kinematics, _config_scene(panda))
    first = MotionPlanner(panda.kinematics, checker, MotionSettings(seed=3, planning_time_s=10.0))
    other = MotionPlanner(panda.kinematics, checker, MotionSettings(seed=11, planning_time_s=10.0))
    again = MotionPlanner(panda.kinematics, checker, MotionSettings(seed=3, planning_time_s=10.0))
    a = first.plan(panda.view_a, panda.view_b)
    b = other.plan(panda.view_a, panda.view_b)
    c = again.plan(panda.view_a, panda.view_b)
    assert a.method == b.method == c.method == "rrtconnect"
    assert np.array_equal(a.waypoints, c.waypoints) and np.array_equal(a.times, c.times)
    assert np.array_equal(a.positions, c.positions) and np.array_equal(a.velocities, c.velocities)
    assert not np.array_equal(a.waypoints, b.waypoints)  # the seed is what made them equal


def test_an_obstacle_at_the_goal_gives_no_safe_path_naming_it(arm):
    centre = arm.link_position(arm.view_b, arm.config.tool_link)
    raw = {"obstacles": [{"name": "crate", "shape": "sphere", "radius": 0.03, "xyz": [float(v) for v in centre]}]}
    checker = CollisionChecker(arm.kinematics, PlanningSceneConfig.from_mapping(raw, arm.config.source))
    planner = MotionPlanner(arm.kinematics, checker, MotionSettings())
    with pytest.raises(NoSafePath) as err:
        planner.plan(arm.view_a, arm.view_b)
    text = str(err.value)
    assert "goal" in text and " - crate" in text and "\n" not in text, text
    with pytest.raises(NoSafePath, match="start configuration is in collision: .* - crate"):
        planner.plan(arm.view_b, arm.view_a)


def test_no_path_within_the_budget_names_the_budget_and_the_contact(panda):
    checker = CollisionChecker(panda.kinematics, _config_scene(panda))
    # a budget that ends before RRT-Connect's first iteration
    planner = MotionPlanner(panda.kinematics, checker, MotionSettings(planning_time_s=1e-7))
    with pytest.raises(NoSafePath) as err:
        planner.plan(panda.view_a, panda.view_b)
    text = str(err.value)
    assert "planning budget of 1e-07 s" in text and "motion.planning_time_s" in text and " - post" in text, text


def test_a_target_outside_the_joint_limits_is_refused_naming_the_joint(panda):
    planner = MotionPlanner(panda.kinematics, panda.checker, MotionSettings())
    goal = panda.view_b.copy()
    goal[3] = panda.kinematics.upper[3] + 0.1
    with pytest.raises(NoSafePath, match="goal is outside the joint limits: panda_joint4 at"):
        planner.plan(panda.view_a, goal)
    with pytest.raises(ValueError, match="7 finite arm joint angles"):
        planner.plan(panda.view_a, goal[:6])
    # a joint just past its limit, within the tolerance, is planned to the limit (here the wrist roll)
    at_limit = panda.view_a.copy()
    at_limit[6] = panda.kinematics.upper[6] + 0.5e-3
    plan = planner.plan(panda.view_a, at_limit)
    assert plan.positions[-1][6] == panda.kinematics.upper[6]
    assert np.all(plan.positions[:, 6] <= panda.kinematics.upper[6])


def test_no_move_and_a_tiny_move(panda):
    planner = MotionPlanner(panda.kinematics, panda.checker, MotionSettings())
    still = planner.plan(panda.view_a, panda.view_a)
    assert len(still.times) == 1 and still.duration == 0.0 and np.array_equal(still.positions[0], panda.view_a)
    assert np.all(still.velocities == 0) and np.all(still.accelerations == 0)
    tiny = panda.view_a + 1e-7
    plan = planner.plan(panda.view_a, tiny)
    _at_rest_at_both_ends(plan, panda.view_a, tiny)
    assert np.all(np.abs(plan.velocities) <= planner.velocity_limits)


def test_the_limits_come_from_the_urdf_the_scale_the_cap_and_the_acceleration_settings(panda):
    k = panda.kinematics
    urdf = np.asarray(k.model.velocityLimit)
    p = MotionPlanner(k, panda.checker, MotionSettings(velocity_scale=0.25, acceleration_rad_s2=(1.5,)))
    assert np.allclose(p.velocity_limits, 0.25 * urdf) and np.allclose(p.acceleration_limits, 1.5)
    capped = MotionPlanner(k, panda.checker, MotionSettings(velocity_scale=1.0, max_velocity_rad_s=0.3,
                                                            acceleration_rad_s2=tuple(range(1, 8))))
    assert np.allclose(capped.velocity_limits, 0.3) and np.allclose(capped.acceleration_limits, np.arange(1, 8))
    slow = capped.plan(panda.view_a, panda.view_b)
    _within_limits(slow, capped)
    fast = p.plan(panda.view_a, panda.view_b)
    assert slow.duration > fast.duration
