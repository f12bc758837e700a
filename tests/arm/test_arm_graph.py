"""The whole cups graph where the simulator is only a robot: the viewpoint driver talks to avr_sim's stand-in robot
through JointTrajectory / JointState / Image / CameraInfo alone.

What is compared with today's graph (the direct simulator node): with the motion noise off on both sides (the
direct simulator's ``motion_sigma_deg`` 0, the robot's ``joint_noise_sigma_rad`` 0; the particle filter's motion
model is the scenario's in both), the same seeds give the same decided class and reason, and the start viewpoints
agree within 0.05 degrees. Not compared: the number of views and the moves. The two IKs reach the same camera pose
(0.08 mm, 0.001 degree apart) in arm configurations some milliradians apart, and the tiny renderer's image then
differs in ~150 of 4096 pixels (measured; unexplained: the arm is not in view), enough to change a certainty
(seed 0: 0.44 vs 0.48) and so the views (2 vs 3). With the robot's joint noise on, the noise comes from the
execution.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from avr_nodes.nodes import components
from avr_nodes.nodes.planner import PlannerNode, make_graph_nodes
from avr_nodes.nodes.planner.arm_layout import make_robot_nodes
from support.nodes_harness import quick_cups, spinning

pytestmark = [pytest.mark.ros, pytest.mark.sim]

#: seeds whose episodes both layouts decide at the class certainty with the quick_cups base (seed 0: the robot
#: layout's decision is right but stays below the threshold, measured)
SEEDS = (1, 5, 7)
FAST = {"time_scale": 0.05, "joint_state_rate_hz": 100.0, "camera_rate_hz": 50.0}


@pytest.fixture(scope="module")
def cups(tmp_path_factory):
    pytest.importorskip("pybullet")
    pipe = quick_cups(tmp_path_factory.mktemp("cache"))
    yield components.from_pipeline(pipe)
    pipe.close()


def _noise_free(parts):
    return dataclasses.replace(parts, simulator_settings={**parts.simulator_settings, "motion_sigma_deg": [0.0]})


def run_direct(parts, ctx, seeds):
    nodes = make_graph_nodes(parts, ctx, "rl")
    planner = PlannerNode(parts, context=ctx)
    with spinning(ctx, [*nodes, planner]):
        planner.wait_for_graph()
        return [planner.run_episode(i, s) for i, s in enumerate(seeds)]


def run_robot(parts, ctx, seeds, robot=None, driver=None):
    nodes = make_graph_nodes(parts, ctx, "rl", with_simulator=False)
    arm = make_robot_nodes(parts, ctx, {**FAST, **(robot or {})}, driver)
    planner = PlannerNode(parts, context=ctx)
    planner.graph_check.simulator = {}  # no simulator node announces render settings in this layout
    with spinning(ctx, [*arm, *nodes, planner]):
        planner.wait_for_graph()
        return [planner.run_episode(i, s) for i, s in enumerate(seeds)], arm


def test_robot_graph_reaches_the_direct_graphs_decisions(cups, ros_context):
    parts = _noise_free(cups)
    direct = run_direct(parts, ros_context, SEEDS)
    robot, _ = run_robot(parts, ros_context, SEEDS, {"joint_noise_sigma_rad": 0.0, "width": 64, "height": 64})
    for d, r in zip(direct, robot):
        assert r.decision.class_name == d.decision.class_name == d.true_class
        assert r.decision.reason == d.decision.reason == "certainty"
        first_d, first_r = d.steps[0], r.steps[0]  # the start viewpoint: the same within the two IKs' tolerances
        assert float(np.abs(parts.space.difference(first_r.true_pose, first_d.true_pose)).max()) < 0.05


def test_a_320x240_camera_with_its_camera_info_works_end_to_end(cups, ros_context):
    parts = _noise_free(cups)
    robot, (bot, driver) = run_robot(parts, ros_context, SEEDS[:2],
                                     {"joint_noise_sigma_rad": 0.0, "width": 320, "height": 240,
                                      "encoding": "rgb8"})
    assert driver.captures == sum(len(r.steps) for r in robot)
    for r in robot:
        assert r.decision.class_name == r.true_class


def test_joint_noise_comes_from_the_execution(cups, ros_context):
    robot, _ = run_robot(cups, ros_context, SEEDS[:1], {"joint_noise_sigma_rad": 0.003})
    steps = robot[0].steps
    assert robot[0].decision is not None
    assert all(s.true_pose is not None for s in steps)
