"""The driver's messages of a planned move: a timed multi-point JointTrajectory (every point with positions,
velocities, accelerations and its time), the one-point form kept as it was, the camera path as a line strip."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from avr_interfaces.convert.checks import ConversionError
from avr_interfaces.convert.markers import TRAJECTORY, trajectory_markers
from avr_interfaces.convert.trajectory import (
    joint_trajectory_to_msg,
    msg_to_joint_trajectory,
    timed_trajectory_to_msg,
)
from avr_interfaces.convert.trajectory_points import msg_to_trajectory_points


@dataclass(frozen=True)
class Plan:
    joint_names: tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray


def _plan(n_points: int = 5) -> Plan:
    t = np.linspace(0.0, 2.0, n_points)
    q = np.column_stack([np.sin(t), t / 2])
    return Plan(("j1", "j2"), t, q, np.column_stack([np.cos(t), np.full_like(t, 0.5)]),
                np.column_stack([-np.sin(t), np.zeros_like(t)]))


def test_a_plan_goes_out_with_every_point_and_comes_back_the_same():
    plan = _plan()
    msg = joint_trajectory_to_msg(plan, frame_id="avr_arm_base")
    assert serialize_message(msg) == serialize_message(timed_trajectory_to_msg(plan, frame_id="avr_arm_base"))
    assert msg.joint_names == ["j1", "j2"] and len(msg.points) == 5 and msg.header.frame_id == "avr_arm_base"
    for i, pt in enumerate(msg.points):
        assert np.allclose(pt.positions, plan.positions[i]) and np.allclose(pt.velocities, plan.velocities[i])
        assert np.allclose(pt.accelerations, plan.accelerations[i])
    back = msg_to_trajectory_points(msg)
    assert np.allclose(back.times, plan.times, atol=1e-9) and np.allclose(back.positions, plan.positions)
    names, goal, duration = msg_to_joint_trajectory(msg)
    assert names == ("j1", "j2") and np.allclose(goal, plan.positions[-1]) and duration == pytest.approx(2.0)


def test_the_one_point_form_is_unchanged():
    msg = joint_trajectory_to_msg(["a", "b"], [0.1, -0.2], 1.25, frame_id="avr_arm_base")
    assert len(msg.points) == 1 and list(msg.points[0].velocities) == [0.0, 0.0]
    assert list(msg.points[0].accelerations) == [] and msg.points[0].time_from_start.nanosec == 250_000_000
    with pytest.raises(ConversionError, match="needs the positions and the duration"):
        joint_trajectory_to_msg(["a", "b"])


@pytest.mark.parametrize("change,match", [
    (lambda p: Plan(p.joint_names, p.times[::-1].copy(), p.positions, p.velocities, p.accelerations),
     "strictly increasing"),
    (lambda p: Plan(p.joint_names, p.times, p.positions[:, :1], p.velocities, p.accelerations),
     r"points.positions.*\(5, 2\)"),
    (lambda p: Plan(("j1", "j1"), p.times, p.positions, p.velocities, p.accelerations), "unique"),
    (lambda p: Plan(p.joint_names, p.times, p.positions, p.velocities * np.nan, p.accelerations), "velocities"),
])
def test_a_bad_plan_is_refused_naming_the_field(change, match):
    with pytest.raises(ConversionError, match=match):
        timed_trajectory_to_msg(change(_plan()))


def test_the_camera_path_is_a_line_strip_in_the_object_frame():
    pts = np.array([[0.1, 0.0, 0.2], [0.0, 0.1, 0.25], [-0.1, 0.0, 0.3]])
    out = trajectory_markers(pts).markers
    assert len(out) == 1 and out[0].id == TRAJECTORY and out[0].header.frame_id == "avr_object"
    assert [(p.x, p.y, p.z) for p in out[0].points] == [tuple(r) for r in pts.tolist()]
    gone = trajectory_markers(np.zeros((0, 3))).markers[0]
    assert gone.action == gone.DELETE


def test_a_reset_request_carries_the_placement_yaw_only_when_given():
    from avr_interfaces import conversions as cv

    plain = cv.ResetRequest("A1", np.array([30.0]), 3).to_msg()
    assert "object_yaw_deg" not in plain.data  # today's message, byte for byte
    assert plain.data == ('{"header": {"frame_id": "", "stamp": {"nanosec": 0, "sec": 0}}, "object": "A1", '
                          '"pose_deg": [30.0], "seed": 3}')
    assert cv.ResetRequest.from_msg(plain).object_yaw_deg is None
    turned = cv.ResetRequest("A1", np.array([30.0]), 3, object_yaw_deg=-150.0).to_msg()
    assert cv.ResetRequest.from_msg(turned).object_yaw_deg == -150.0
    with pytest.raises(ConversionError, match="object_yaw_deg"):
        cv.ResetRequest("A1", np.array([30.0]), 3, object_yaw_deg=float("nan")).to_msg()
