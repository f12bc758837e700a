"""The shipped arm without a turntable (``iiwa_fixed``) in the robot layout: ten evaluate episodes on cups run to
the end, and every joint trajectory the viewpoint_driver commanded, replayed between its points in a pybullet world
of its own (``trajectory_replay``: not ``core.collision``), touches neither the table, nor the object body, nor the
obstacles, nor the arm itself."""
from __future__ import annotations

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from trajectory_replay import Commanded, ReplayChecker

from avr_interfaces import topics
from avr_nodes.core.arm_config import arm_config_file, load_arm_config
from avr_nodes.nodes import components
from avr_nodes.nodes.planner import PlannerNode, make_graph_nodes
from avr_nodes.nodes.planner.arm_layout import make_robot_nodes, use_layout
from support.nodes_harness import quick_cups, spinning

pytestmark = [pytest.mark.ros, pytest.mark.sim, pytest.mark.slow]

ARM = "iiwa_fixed"
EPISODES = 10
FAST = {"time_scale": 0.05, "joint_state_rate_hz": 100.0, "camera_rate_hz": 50.0}


@pytest.fixture(scope="module")
def cups(tmp_path_factory):
    pytest.importorskip("pybullet")
    if not arm_config_file(ARM).is_file():
        pytest.skip(f"the shipped arm configuration {ARM} is not there yet")
    pipe = quick_cups(tmp_path_factory.mktemp("cache"))
    yield components.from_pipeline(pipe)
    pipe.close()


def test_the_replay_check_finds_contacts_with_the_table_the_object_and_the_arm_itself():
    """The independent check can fail: straight into the table, through the object body, folded onto itself."""
    cfg = load_arm_config(ARM)
    check = ReplayChecker(cfg)
    try:
        home = np.asarray(_home(cfg))
        assert check.contacts(home) == []
        down = home.copy()
        down[1] += 1.2  # the shoulder forward: the forearm and the flange into the table
        hits, _ = check.check(home, [_straight(cfg, down)])
        assert hits and any(p.endswith(" - table") for h in hits for p in h.pairs)
        assert hits[0].time_s > 0.0  # the first samples were free: the path is checked between its points
        # the wrist folded back onto the forearm (found by sampling the joint ranges; inside every joint limit)
        folded = np.array([-2.23, 0.71, 0.87, 0.48, -0.69, 2.08, 2.94])
        assert "lbr_iiwa_link_5 - lbr_iiwa_link_7" in check.contacts(folded)
        object_hit = [p for q in _sweep_to_object(cfg, home) for p in check.contacts(q)]
        assert "object" in " ".join(object_hit)
    finally:
        check.close()


def _home(cfg):
    from avr_nodes.core.kinematics import ArmKinematics

    return ArmKinematics(cfg).home_q


def _straight(cfg, goal):
    return Commanded(tuple(cfg.arm_joints), np.array([1.0]), np.asarray(goal).reshape(1, -1), None)


def _sweep_to_object(cfg, home):
    """Camera positions pushed toward the object axis: some of them inside the object cylinder."""
    from avr_nodes.core.kinematics import ArmKinematics, IKFailed, look_at

    kin = ArmKinematics(cfg)
    out = []
    for x in (-0.06, -0.03, 0.0):
        eye = np.array([x, 0.0, 0.12])
        try:
            out.append(kin.solve(eye, look_at(eye, eye + np.array([1.0, 0.0, -0.3])), home, best_effort=True))
        except IKFailed:
            continue
    return out


def test_ten_evaluate_episodes_on_cups_never_touch_the_table_the_object_or_the_arm(cups, ros_context):
    cfg = load_arm_config(ARM)
    assert cfg.turntable_joint is None
    nodes = make_graph_nodes(cups, ros_context, "rl", with_simulator=False)
    robot, driver = make_robot_nodes(cups, ros_context, FAST, None, arm_config=ARM)
    start = robot.scene.q.copy()  # where the arm is before the first trajectory
    planner = PlannerNode(cups, context=ros_context, parameter_overrides=[Parameter("step_timeout", value=60.0)])
    use_layout(planner, "robot")
    commanded: list = []
    probe = Node("trajectory_probe", context=ros_context)
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    probe.sub = probe.create_subscription(topics.JOINT_TRAJECTORY.msg_type, topics.JOINT_TRAJECTORY.name,
                                          commanded.append, reliable)
    with spinning(ros_context, [robot, driver, *nodes, probe, planner]):
        planner.wait_for_graph(timeout=60.0)
        results = [planner.run_episode(i, 11 + i, "evaluate") for i in range(EPISODES)]
        trajectories = [Commanded.from_msg(m) for m in commanded]
        placements = robot.placements
    assert len(results) == EPISODES and all(r.decision is not None for r in results)
    assert all(r.true_class in cups.class_names for r in results)
    assert placements == EPISODES  # every episode's object was placed (and acknowledged: evaluate scored it)
    assert len(trajectories) == sum(len(r.steps) for r in results) == driver.captures
    assert all(set(t.joint_names) == set(cfg.arm_joints) for t in trajectories)
    check = ReplayChecker(cfg, step_rad=0.01)
    try:
        hits, samples = check.check(start, trajectories)
    finally:
        check.close()
    assert samples > len(trajectories)
    report = [f"trajectory {h.trajectory} at {h.time_s:.3f} s: {', '.join(h.pairs)}" for h in hits[:10]]
    assert not hits, f"{len(hits)} of {samples} samples touch something: " + "; ".join(report)
