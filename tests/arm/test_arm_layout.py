"""The planner's ``--layout``: 'robot' brings up avr_sim's stand-in robot and the viewpoint_driver instead of the
simulator node, and the planner then names the viewpoint_driver when a capture stays out."""
from __future__ import annotations

import time

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.core.arm_config import load_arm_config
from avr_nodes.core.scenario import Scenario
from avr_nodes.core.travel import joint_travel
from avr_nodes.nodes.planner import PlannerNode, StepError, make_graph_nodes
from avr_nodes.nodes.planner.arm_layout import arm_view_overrides, use_layout
from avr_nodes.nodes.planner.cli import DEFAULT_LAYOUT, _parse
from support.nodes_harness import spinning, synthetic_components

pytestmark = pytest.mark.ros


class SilentCapture(Node):
    """Takes capture requests and never answers (a driver whose arm or camera is gone)."""

    def __init__(self, **kw):
        super().__init__("viewpoint_driver", **kw)
        self.pubs = [topics.create_publisher(self, topics.IMAGE), topics.create_publisher(self, topics.CAMERA_POSE)]
        self.subs = [topics.create_subscription(self, topics.SIM_RESET, lambda _: None),
                     topics.create_subscription(self, topics.MOVE, lambda _: None)]


def _planner(parts, ctx, **params):
    return PlannerNode(parts, context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def test_the_layout_option_and_its_default():
    assert DEFAULT_LAYOUT == "simulator"
    assert _parse(["--layout", "robot"])[0].layout == "robot"
    assert _parse([])[0].layout == DEFAULT_LAYOUT
    with pytest.raises(SystemExit):
        _parse(["--layout", "arm"])


def test_in_the_robot_layout_a_missing_capture_names_the_viewpoint_driver(ros_context):
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, "random", with_simulator=False)
    nodes.append(SilentCapture(context=ros_context))
    planner = _planner(parts, ros_context, step_timeout=1.0)
    use_layout(planner, "robot")
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph(timeout=10.0)
        with pytest.raises(StepError, match=r"no message on 'avr/image'.*is the viewpoint_driver node running"):
            planner.run_episode(0, 1, "recognize")


def test_in_the_robot_layout_the_startup_check_names_the_viewpoint_driver(ros_context):
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, "random", with_simulator=False)
    planner = _planner(parts, ros_context)
    use_layout(planner, "robot")
    with spinning(ros_context, [*nodes, planner]):
        with pytest.raises(StepError, match=r"nobody publishes 'avr/image' \(viewpoint_driver\)"):
            planner.wait_for_graph(timeout=0.5)


def test_unknown_layout_is_refused(ros_context):
    with pytest.raises(ValueError, match=r"unknown layout 'arm'.*'simulator', 'robot'"):
        make_graph_nodes(synthetic_components(), ros_context, "random", layout="arm")


@pytest.mark.sim
def test_the_robot_layout_brings_up_the_robot_and_the_driver_and_decides(ros_context, tmp_path):
    pytest.importorskip("pybullet")
    from avr_nodes.nodes import components
    from support.nodes_harness import quick_cups

    pipe = quick_cups(tmp_path / "cache")
    try:
        parts = components.from_pipeline(pipe)
        nodes = make_graph_nodes(parts, ros_context, "rl", layout="robot")
        assert [n.get_name() for n in nodes[:2]] == ["robot", "viewpoint_driver"]
        assert "simulator" not in [n.get_name() for n in nodes]
        planner = _planner(parts, ros_context, step_timeout=60.0)
        use_layout(planner, "robot")
        seen = Node("travel_probe", context=ros_context)
        joints: dict[int, object] = {}
        travel: dict[int, cv.TravelReport] = {}
        seen.subs = [  # type: ignore[attr-defined]
            topics.create_subscription(seen, topics.JOINT_STATES, lambda m: joints.__setitem__(cv.stamp_of(m), m)),
            topics.create_subscription(seen, topics.TRAVEL, lambda m: travel.__setitem__(cv.stamp_of(m),
                                                                                          cv.TravelReport.from_msg(m)))]
        try:
            with spinning(ros_context, [*nodes, planner, seen]):
                planner.wait_for_graph(timeout=30.0)
                res = planner.run_episode(0, 1, "evaluate")
                deadline = time.monotonic() + 5.0
                while len(travel) < len(res.steps) and time.monotonic() < deadline:
                    time.sleep(0.02)
        finally:
            for n in [*nodes, seen]:
                n.destroy_node()
        assert res.decision is not None and res.decision.class_name == res.true_class
        # the driver reports the arm's travel with every capture, from the joints it measured: none for the
        # episode's start, |delta q| (turntable wrapped) between two settled captures for each move
        assert len(res.steps) >= 2 and res.steps[0].travel_rad == 0.0 and res.steps[0].duration_s == 0.0
        assert all(s.travel_rad is not None and s.travel_rad > 0.0 and s.duration_s > 0.0 for s in res.steps[1:])
        assert res.travel_rad == pytest.approx(sum(s.travel_rad for s in res.steps))
        stamps = sorted(travel)
        assert len(stamps) == len(res.steps) and set(stamps) <= set(joints)
        for a, b in zip(stamps, stamps[1:]):
            (_, q0), (_, q1) = cv.msg_to_joint_state(joints[a]), cv.msg_to_joint_state(joints[b])
            assert travel[b].joint_rad == pytest.approx(joint_travel(q0[:-1], q1[:-1], q0[-1], q1[-1]))
        assert [travel[s].joint_rad for s in stamps] == pytest.approx([s.travel_rad for s in res.steps])
    finally:
        pipe.close()


def test_the_robot_layouts_camera_sees_exactly_the_models_input_and_executes_faster_than_real_time():
    import dataclasses

    from avr_nodes.nodes.planner.arm_layout import SIM_JOINT_NOISE_RAD, SIM_TIME_SCALE, robot_settings

    cups = {"object_set": "cups", "dims": 1, "width": 64, "height": 48, "fov_deg": 25.0, "radius": 0.4,
            "background": "mild", "image_noise_sigma": 2.0, "motion_sigma_deg": [1.0]}
    parts = dataclasses.replace(synthetic_components(), simulator_settings=cups)
    out = robot_settings(parts)
    assert out == {"object_set": "cups", "width": 64, "height": 48, "fov_deg": 25.0, "encoding": "mono8",
                   "background": "mild", "image_noise_sigma": 2.0, "time_scale": SIM_TIME_SCALE,
                   "joint_noise_sigma_rad": SIM_JOINT_NOISE_RAD}
    assert 0 < SIM_TIME_SCALE < 1 and 0 < SIM_JOINT_NOISE_RAD < 0.002  # faster than real time; a Panda's noise
    other = robot_settings(parts, width=320, height=240, encoding="rgb8", time_scale=1.0)  # a camera of its own
    assert (other["width"], other["height"], other["encoding"], other["time_scale"]) == (320, 240, "rgb8", 1.0)


def test_the_arm_config_option_needs_the_robot_layout_and_a_readable_file(tmp_path, capsys):
    from avr_nodes.nodes.planner.cli import main

    assert _parse(["--layout", "robot", "--arm-config", "iiwa_fixed"])[0].arm_config == "iiwa_fixed"
    assert _parse(["--layout", "robot"])[0].arm_config is None  # the driver's and the robot's default
    for argv in (["--arm-config", "iiwa_fixed"], ["--layout", "robot", "--coordinator-only", "--arm-config", "x"]):
        with pytest.raises(SystemExit):
            _parse(argv)
    assert "--arm-config needs --layout robot" in capsys.readouterr().err
    missing = tmp_path / "my_arm.yaml"
    assert main(["--layout", "robot", "--arm-config", str(missing), "--no-record", "--no-plots"]) == 2
    assert f"planner: --arm-config {missing}: cannot read the arm configuration" in capsys.readouterr().err


@pytest.mark.sim
def test_the_robot_and_the_driver_get_the_same_arm_configuration_and_any_object_set(ros_context, tmp_path):
    import dataclasses

    import yaml

    from avr_nodes.nodes.planner.arm_layout import make_robot_nodes

    pytest.importorskip("pybullet")
    sets = tmp_path / "toys4.yaml"
    sets.write_text(yaml.safe_dump({"name": "toys4", "classes": [
        {"name": f"toy{i}", "mesh": f"pybullet_data:random_urdfs/{n:03d}/{n:03d}.obj", "size_m": 0.1}
        for i, n in enumerate((120, 121, 122, 123))]}))
    sim = {"object_set": str(sets), "dims": 1, "width": 32, "height": 32, "fov_deg": 30.0, "radius": 0.4,
           "fixed_elevation_deg": 20.0, "elevation_min_deg": 10.0, "elevation_max_deg": 80.0, "encoding": "mono8"}
    parts = dataclasses.replace(synthetic_components(), simulator_settings=sim)
    robot, driver = make_robot_nodes(parts, ros_context, {"cache_dir": str(tmp_path)}, arm_config="iiwa_fixed")
    try:
        assert robot.params["arm_config"] == driver.params["arm_config"] == "iiwa_fixed"
        assert robot.params["object_set"] == str(sets) and robot.scene.stage.object_set.class_names[0] == "toy0"
        assert robot.movable == list(driver.names)  # what the driver commands is what the robot has
    finally:
        robot.destroy_node()
        driver.destroy_node()


def test_an_arm_without_a_turntable_limits_the_scenarios_views_to_its_reach_unless_the_user_did():
    """planner --arm-config iiwa_fixed: the scenario's views are the arm's reach (so the experience base is trained
    on moves the arm can make); a turntable arm or limits the user gave leave the scenario as it is."""
    reach = load_arm_config("iiwa_fixed").view_limits()
    sectors = [list(s) for s in reach.azimuth_deg]
    assert sectors and reach.elevation_deg is not None
    cups = arm_view_overrides("iiwa_fixed", "cups", {})
    assert cups == {"view_azimuth_sectors": sectors}  # 1-D: no elevation band
    figures = arm_view_overrides("iiwa_fixed", "figures", {})
    assert figures == {"view_azimuth_sectors": sectors, "view_elevation_band": list(reach.elevation_deg)}
    limited = Scenario.load("figures").replace(**figures)  # the keys are valid scenario keys
    assert limited.view_limits() == reach
    assert arm_view_overrides("panda_turntable", "cups", {}) == {}
    assert arm_view_overrides("iiwa_fixed", "cups", {"view_azimuth_sectors": [[150, 200]]}) == {}
