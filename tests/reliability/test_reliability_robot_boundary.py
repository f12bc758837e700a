"""The robot boundary under outside attack (issue 32, items 1, 6 and 7), the hostile messages sent from a process
of its own (``sensor_outsider.py``, ``outsider.py``) on a ROS domain of the test's own.

A viewpoint_driver (the cups capture settings: 64 x 64, 30 degrees, 1-D at 20 degrees) spun by the product's
executor wrapper (``GraphSpinner``), an ideal controller that jumps to each trajectory's goal and a camera in this
process; a CameraInfo of huge finite intrinsics is dropped and the last good one kept; an unexpected exception in a
callback is reported and the executor goes on; when the executor stops all the same, the planner's open step and
every later one fail at once; forged travel is refused; bad camera frames and another publisher's joint states
are dropped and counted while the capture waits for good ones.
"""
from __future__ import annotations

import time

import numpy as np
import outsider
import pytest
import sensor_outsider
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState
from trajectory_msgs.msg import JointTrajectory

from avr_interfaces import conversions as cv
from avr_interfaces import frames, topics
from avr_interfaces.convert.trajectory import (
    PinholeCamera,
    camera_info_to_msg,
    msg_to_camera_info,
    msg_to_joint_trajectory,
)
from avr_nodes.core.camera_input import Intrinsics, ModelInput, check_intrinsics, crop_window
from avr_nodes.nodes.planner import PlannerNode
from avr_nodes.nodes.planner.bringup import GraphSpinner
from avr_nodes.nodes.planner.coordinator import GraphStopped, StepError
from avr_nodes.nodes.viewpoint_driver import ViewpointDriverNode
from support.nodes_harness import synthetic_components

pytestmark = [pytest.mark.ros]

CAPTURE = dict(dims=1, width=64, height=64, fov_deg=30.0, radius=0.4, fixed_elevation_deg=20.0,
               elevation_min_deg=10.0, elevation_max_deg=80.0)
MODEL = ModelInput(64, 64, 30.0)
GOOD = PinholeCamera.from_fov(64, 64, 30.0)
#: the probe's CameraInfo: finite, huge intrinsics
HUGE_K = [1e308, 0.0, 1e308, 0.0, 1e308, 1e308, 0.0, 0.0, 1.0]


def _until(condition, timeout: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


class Arm(Node):
    """Joint states of the driver's joints at 50 Hz that jump to each trajectory's goal (an ideal controller)."""

    def __init__(self, names, positions, **kw):
        super().__init__("ideal_arm", **kw)
        self.names, self.q = list(names), np.asarray(positions, np.float64)
        self.pub = self.create_publisher(JointState, topics.ROBOT_JOINT_STATES.name, qos_profile_sensor_data)
        self.sub = self.create_subscription(JointTrajectory, topics.JOINT_TRAJECTORY.name, self.on_trajectory, 10)
        self.timer = self.create_timer(0.02, self.tick)

    def on_trajectory(self, msg):
        names, goal, _ = msg_to_joint_trajectory(msg)
        self.q = np.array([goal[names.index(n)] for n in self.names])

    def tick(self):
        now = self.get_clock().now().nanoseconds
        self.pub.publish(cv.joint_state_to_msg(self.names, self.q, cv.make_header(now, frames.BASE)))


class Camera(Node):
    """A 64 x 64 mono8 camera of the model's field of view at 30 Hz; its CameraInfo ``infos`` times once heard
    (then only frames), its frames only while ``gate()`` holds."""

    def __init__(self, infos: int = 10**9, gate=lambda: True, **kw):
        super().__init__("good_camera", **kw)
        self.infos, self.gate, self.sent_infos = infos, gate, 0
        self.pub_image = self.create_publisher(Image, topics.CAMERA_IMAGE.name, qos_profile_sensor_data)
        self.pub_info = self.create_publisher(CameraInfo, topics.CAMERA_INFO.name, qos_profile_sensor_data)
        self.timer = self.create_timer(1 / 30, self.tick)

    def tick(self):
        header = cv.make_header(self.get_clock().now().nanoseconds, frames.CAMERA_OPTICAL)
        if self.sent_infos < self.infos and self.pub_info.get_subscription_count() > 0:
            self.pub_info.publish(camera_info_to_msg(GOOD, header, frames.CAMERA_OPTICAL))
            self.sent_infos += 1
        if self.gate():
            self.pub_image.publish(cv.image_to_msg(np.full((64, 64), 128, np.uint8), header))


class Probe(Node):
    """Sends reset requests; keeps the errors and the captured images, counts the hostile sensor messages it hears
    (CameraInfo of huge intrinsics, joint states of joints the arm has not)."""

    def __init__(self, **kw):
        super().__init__("boundary_probe", **kw)
        self.errors: list[cv.NodeError] = []
        self.images: list[Image] = []
        self.pub = topics.create_publisher(self, topics.SIM_RESET)
        self.subs = [topics.create_subscription(self, topics.ERRORS,
                                                lambda m: self.errors.append(cv.NodeError.from_msg(m))),
                     topics.create_subscription(self, topics.IMAGE, self.images.append),
                     self.create_subscription(CameraInfo, topics.CAMERA_INFO.name, self.on_info,
                                              qos_profile_sensor_data),
                     self.create_subscription(JointState, topics.ROBOT_JOINT_STATES.name, self.on_joints,
                                              qos_profile_sensor_data)]
        self.huge_infos = self.foreign_joints = 0

    def on_info(self, msg):
        self.huge_infos += msg.k[0] == HUGE_K[0]

    def on_joints(self, msg):
        self.foreign_joints += "gripper_left" in msg.name

    def reset(self) -> int:
        stamp = self.get_clock().now().nanoseconds
        self.pub.publish(cv.ResetRequest("A1", np.array([30.0]), 0, cv.make_header(stamp, frames.OBJECT)).to_msg())
        return stamp


def _driver(ctx) -> ViewpointDriverNode:
    over = [Parameter("settle_timeout_s", value=3.0), Parameter("image_timeout_s", value=3.0)]
    return ViewpointDriverNode(dict(CAPTURE), context=ctx, parameter_overrides=over)


def _capture(probe: Probe, spinner: GraphSpinner) -> int:
    """One reset request, once the driver hears it; waits for its capture or an error."""
    assert _until(lambda: probe.pub.get_subscription_count() >= 1)
    stamp = probe.reset()
    _until(lambda: bool(probe.images or probe.errors) or spinner.error is not None, timeout=30.0)
    return stamp


def _cell(ctx, camera: Camera) -> tuple[ViewpointDriverNode, Probe, list[Node]]:
    driver = _driver(ctx)
    arm = Arm(driver.names, np.append(driver.arm.home_q, 0.0), context=ctx)
    probe = Probe(context=ctx)
    return driver, probe, [driver, arm, camera, probe]


# ---------------------------------------------------------------------------------------------- item 1: intrinsics
def test_huge_intrinsics_are_a_refusal_not_an_overflow():
    with pytest.raises(cv.ConversionError, match=r"principal point .* lies outside the 64x64 image"):
        msg_to_camera_info(camera_info_to_msg(PinholeCamera(64, 64, 1e308, 1e308, 1e308, 1e308)))
    narrow = Intrinsics(64, 64, 1e308, 1e308, 31.5, 31.5)  # finite, principal point inside: sees nothing
    with pytest.raises(ValueError, match="sees less than the model's field of view"):
        crop_window(narrow, MODEL)  # was: OverflowError (cannot convert float infinity to integer)
    with pytest.raises(ValueError, match="sees less than the model's field of view"):
        check_intrinsics(narrow, MODEL)
    with pytest.raises(ValueError, match="principal point"):
        check_intrinsics(Intrinsics(64, 64, 100.0, 100.0, 80.0, 31.5), MODEL)
    with pytest.raises(ValueError, match="finite"):
        check_intrinsics(Intrinsics(64, 64, float("nan"), 100.0, 31.5, 31.5), MODEL)
    check_intrinsics(Intrinsics(64, 64, GOOD.fx, GOOD.fy, GOOD.cx, GOOD.cy), MODEL)  # the model's own camera


def test_a_camera_info_flood_of_huge_intrinsics_keeps_the_last_good_one(ros_context_factory):
    domain = outsider.domain(71)
    ctx = ros_context_factory(domain)
    camera = Camera(infos=10, context=ctx)  # its intrinsics a few times, then frames only
    driver, probe, nodes = _cell(ctx, camera)
    hostile = None
    with GraphSpinner(ctx, nodes) as spinner:
        try:
            assert _until(lambda: camera.sent_infos >= 10)
            hostile = sensor_outsider.spawn({"node": "hostile_camera", "rate_hz": 500.0, "publish": [
                {"kind": "camera_info", "width": 64, "height": 64, "k": HUGE_K}]}, domain)
            sensor_outsider.wait_flooding(hostile)
            assert _until(lambda: probe.huge_infos >= 20)  # the flood is there
            _capture(probe, spinner)
        finally:
            err = outsider.leave(hostile) if hostile is not None else ""
        assert spinner.error is None, f"the executor stopped: {spinner.error!r}"
        assert not probe.errors, [e.message for e in probe.errors]
        assert len(probe.images) == 1, err  # converted with the last good intrinsics
        assert driver.dropped["camera_info"] >= 20 and driver.dropped["callback_error"] == 0


def test_an_unexpected_exception_in_a_callback_is_reported_and_the_node_goes_on(ros_context_factory, monkeypatch):
    domain = outsider.domain(73)
    ctx = ros_context_factory(domain)
    driver, probe, nodes = _cell(ctx, Camera(context=ctx))
    real_go, calls = driver._go, []

    def go_once_broken(*args, **kw):
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError("injected kinematics defect")
        return real_go(*args, **kw)

    monkeypatch.setattr(driver, "_go", go_once_broken)
    reset = cv.ResetRequest("A1", np.array([30.0]), 0, cv.make_header(time.time_ns(), frames.OBJECT))
    with GraphSpinner(ctx, nodes) as spinner:
        hostile = outsider.spawn({"node": "hostile", "wait_for": {topics.SIM_RESET.name: 1},
                                  "messages": [{"topic": topics.SIM_RESET.name, "data": reset.to_msg().data}]}, domain)
        try:
            assert outsider.wait_sent(hostile) == 1
        finally:
            outsider.leave(hostile)
        assert _until(lambda: bool(probe.errors))
        text = probe.errors[0].message
        assert text.startswith("viewpoint_driver: unexpected RuntimeError in the callback of 'avr/sim/reset'"), text
        assert "injected kinematics defect" in text and "the node goes on" in text
        assert driver.dropped["callback_error"] == 1
        probe.errors.clear()
        _capture(probe, spinner)  # the next request is answered
        assert spinner.error is None, f"the executor stopped: {spinner.error!r}"
        assert not probe.errors, [e.message for e in probe.errors]
        assert len(probe.images) == 1


class Fatal(BaseException):
    """A failure no callback guard catches (beyond ``Exception``)."""


class Killer(Node):
    """Raises :class:`Fatal` from a timer once ``armed()`` holds: the executor that spins it stops."""

    def __init__(self, armed, **kw):
        super().__init__("killer", **kw)
        self.armed = armed
        self.timer = self.create_timer(0.05, self.tick)

    def tick(self):
        if self.armed():
            self.timer.cancel()
            raise Fatal("the executor's own failure")


def test_when_the_executor_stops_the_planners_open_step_and_the_run_end_at_once(ros_context):
    planner = PlannerNode(synthetic_components(), context=ros_context,
                          parameter_overrides=[Parameter("step_timeout", value=120.0)])
    killer = Killer(lambda: planner.inbox.current is not None, context=ros_context)
    with GraphSpinner(ros_context, [planner, killer]) as spinner:
        with pytest.raises(GraphStopped, match="the graph's executor stopped: Fatal: the executor's own failure"):
            planner.run_episode(0, 1, "recognize")  # the open step fails at once, not after step_timeout
        assert isinstance(spinner.error, Fatal)
        with pytest.raises(GraphStopped, match="the run ends"):
            planner.wait_for_graph()  # what the planner's run loop asks after a failed episode: the run stops
        with pytest.raises(GraphStopped):
            planner.run_episode(1, 2, "recognize")
    planner.destroy_node()
    killer.destroy_node()


# ---------------------------------------------------------------------------------------------- item 6: travel
def test_forged_travel_is_refused_and_the_steps_own_report_kept(ros_context_factory):
    domain = outsider.domain(77)
    ctx = ros_context_factory(domain)
    planner = PlannerNode(synthetic_components(), context=ctx)
    with GraphSpinner(ctx, [planner]):
        stamp = planner._new_stamp()  # the running step

        def travel(rad, s):
            return {"topic": topics.TRAVEL.name,
                    "data": cv.TravelReport(rad, s, cv.make_header(stamp)).to_msg().data}

        hostile = outsider.spawn({"node": "hostile", "wait_for": {topics.TRAVEL.name: 1},
                                  "messages": [travel(1e300, 1.0), travel(2.0, 1e300), travel(65.0, 1.0),
                                               travel(1.5, 2.0)]}, domain)
        try:
            assert outsider.wait_sent(hostile) == 4
        finally:
            outsider.leave(hostile)
        assert _until(lambda: topics.TRAVEL.name in planner.inbox.received(stamp))
        kept = planner.inbox.received(stamp)[topics.TRAVEL.name]
        assert (kept.joint_rad, kept.duration_s) == (1.5, 2.0)  # the plausible one, not 1e300
        assert planner.dropped["refused"] == 3
    planner.destroy_node()


# ---------------------------------------------------------------------------------------------- item 7: the boundary
def test_bad_camera_frames_are_dropped_and_counted_and_the_capture_waits_for_a_good_one(ros_context_factory):
    domain = outsider.domain(80)
    ctx = ros_context_factory(domain)
    holder: list[ViewpointDriverNode] = []
    # the good camera's frames come only once the driver has dropped bad ones during the capture
    camera = Camera(gate=lambda: bool(holder) and holder[0].dropped["camera_frame"] >= 4, context=ctx)
    driver, probe, nodes = _cell(ctx, camera)
    holder.append(driver)
    hostile = None
    with GraphSpinner(ctx, nodes) as spinner:
        try:
            hostile = sensor_outsider.spawn({"node": "hostile_camera", "rate_hz": 200.0, "publish": [
                {"kind": "image", "width": 32, "height": 32, "encoding": "mono8"},
                {"kind": "image", "width": 64, "height": 64, "encoding": "16UC1"}]}, domain)
            sensor_outsider.wait_flooding(hostile)
            _capture(probe, spinner)
        finally:
            err = outsider.leave(hostile) if hostile is not None else ""
        assert spinner.error is None, f"the executor stopped: {spinner.error!r}"
        assert not probe.errors, [e.message for e in probe.errors]
        assert len(probe.images) == 1, err
        assert driver.dropped["camera_frame"] >= 4


def test_joint_states_of_another_publisher_are_dropped_and_counted(ros_context_factory):
    domain = outsider.domain(83)
    ctx = ros_context_factory(domain)
    driver, probe, nodes = _cell(ctx, Camera(context=ctx))
    hostile = None
    with GraphSpinner(ctx, nodes) as spinner:
        try:
            hostile = sensor_outsider.spawn({"node": "hostile_arm", "rate_hz": 200.0, "publish": [
                {"kind": "joint_states", "names": ["gripper_left", "gripper_right"]}]}, domain)
            sensor_outsider.wait_flooding(hostile)
            assert _until(lambda: probe.foreign_joints >= 20)  # the other publisher is there
            _capture(probe, spinner)
        finally:
            err = outsider.leave(hostile) if hostile is not None else ""
        assert spinner.error is None, f"the executor stopped: {spinner.error!r}"
        assert not probe.errors, [e.message for e in probe.errors]
        assert len(probe.images) == 1, err
        assert driver.dropped["foreign_joint_states"] >= 1


def test_a_capture_producer_silent_beyond_the_limit_ends_the_run_with_one_message(ros_context):
    """Nobody publishes on avr/image (a robot or camera killed or stopped): the first episode fails after its step
    timeout as before; once the silence is longer than silence_limit_s, the episode ends the run, and every later
    call says why, at once."""
    planner = PlannerNode(synthetic_components(), context=ros_context,
                          parameter_overrides=[Parameter("step_timeout", value=1.0),
                                               Parameter("silence_limit_s", value=1.6)])
    with GraphSpinner(ros_context, [planner]):
        with pytest.raises(StepError, match="no message on 'avr/image'") as first:
            planner.run_episode(0, 1, "recognize")
        assert not isinstance(first.value, GraphStopped)
        with pytest.raises(GraphStopped, match=r"has published nothing on 'avr/image' for \d+ s, more than "
                                               r"silence_limit_s = 1.6 s.*the run ends"):
            planner.run_episode(1, 2, "recognize")
        with pytest.raises(GraphStopped, match="silence_limit_s"):
            planner.wait_for_graph()  # the run loop's question after a failed episode: the run stops
    planner.destroy_node()
