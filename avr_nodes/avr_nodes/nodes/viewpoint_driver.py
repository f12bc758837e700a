"""``viewpoint_driver``: the bridge from the planner's viewpoint moves to a real arm's standard interfaces.

For each capture request (``avr/sim/reset``: the episode's start viewpoint; ``avr/move``: a relative move, degrees
in the object frame) it computes the target viewpoint (``PoseSpace.wrap``, the one rule of every driver), the arm
joints and turntable angle by inverse kinematics from the arm's URDF (``core.kinematics``; the arm configuration
file, ``core.arm_config``), publishes a ``trajectory_msgs/JointTrajectory`` on ``arm_controller/joint_trajectory``,
waits until ``joint_states`` settle (every commanded joint within the settle tolerance of its goal and still; a
timeout is an error), takes the first ``camera/image_raw`` frame stamped at or after the settle time (a camera that
stays silent, or sends only older frames, is an error), converts it by its ``camera/camera_info`` to the model's
input (``core.camera_input``: crop to the model's field of view, resize, encoding) and publishes the capture as
avr_sim's simulator does: ``avr/image``, ``avr/camera_pose`` (the viewpoint reached, from forward kinematics of the
measured joints), ``avr/joint_states`` and ``avr/travel`` (the arm's joint-space travel since the previous capture,
from the measured joints at both settles, and the measured time from command to settle; zero for a reset, as the
simulator's), all with the request's stamp; ``avr/markers`` shows the hemisphere, the
path and the next viewpoint. Errors go to ``avr/errors`` with the request's stamp (the planner stops the episode at
once). A viewpoint the arm cannot reach is replaced by the nearest reachable one (logged; the capture's camera pose
is where the camera went). With ``place_objects`` (the simulator only) a reset request is also forwarded to
``avr/sim/place``. No pybullet, no avr_sim.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from geometry_msgs.msg import Vector3Stamped
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Header, String

from avr_interfaces import conversions as cv
from avr_interfaces import frames, topics
from avr_interfaces.convert.markers import viewing_markers
from avr_interfaces.convert.trajectory import joint_trajectory_to_msg, msg_to_camera_info
from avr_nodes.core.arm_config import DEFAULT_ARM, load_arm_config
from avr_nodes.core.camera_input import Intrinsics, ModelInput, to_model_input
from avr_nodes.core.kinematics import ArmKinematics, Reach
from avr_nodes.core.params import Param, ParameterError
from avr_nodes.core.scenario import Scenario
from avr_nodes.core.travel import Travel, joint_travel
from avr_nodes.core.types import PoseSpace

from .common import LOG_THROTTLE_S, ErrorReporter, declare, describe, run_single, scenario_param

PARAMETERS: tuple[Param, ...] = (
    scenario_param(),
    Param("arm_config", DEFAULT_ARM, "arm configuration: a shipped name or a YAML path (docs/your-arm.md)"),
    Param("centre_height", -1.0, "hemisphere centre above the turntable, m (-1: the arm configuration's)", lo=-1.0,
          hi=5.0),
    Param("settle_tolerance_rad", 0.0, "settle tolerance per joint, rad (0: the arm configuration's)", lo=0.0,
          hi=1.0),
    Param("settle_timeout_s", 5.0, "seconds beyond the trajectory's duration to wait for the joints to settle",
          lo=0.01, hi=600.0),
    Param("image_timeout_s", 2.0, "seconds after settling to wait for a camera frame", lo=0.01, hi=600.0),
    Param("reader_wait_s", 2.0, "an episode's first image waits at most this long (from the reset request) until "
          "the avr/image readers the planner counts are matched (as the simulator's)", lo=0.0, hi=60.0),
    Param("place_objects", False, "simulator only: forward each reset request to avr/sim/place"),
)

#: the capture settings read from the scenario (the names of avr_nodes.assembly.simulator_settings)
CAPTURE_KEYS = ("dims", "width", "height", "fov_deg", "radius", "fixed_elevation_deg", "elevation_min_deg",
                "elevation_max_deg")


@dataclass
class Pending:
    """One capture request on its way: the goal, and what has been seen of it."""

    header: Header
    reach: Reach
    target_pose: np.ndarray  # the commanded viewpoint (the pose space's dims)
    sent_ns: int
    settle_by_ns: int  # deadline of the motion
    earliest_ns: int  # the controller cannot be there before this
    settled_ns: int | None = None
    image_by_ns: int = 0
    stale: list[int] = field(default_factory=list)  # stamps of frames older than the settle time
    joints: np.ndarray | None = None  # measured positions at settling (ArmConfig.joint_names order)
    reset: bool = False  # an episode's start viewpoint: its travel is not the policy's (reported as 0)
    readers: int = 0  # a reset's: the avr/image readers the planner counts (ResetRequest.image_readers)


class ViewpointDriverNode(Node):
    """The driver; ``capture`` (optional, in-process) gives the capture settings instead of the scenario file."""

    def __init__(self, capture: dict[str, Any] | None = None, node_name: str = "viewpoint_driver",
                 **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self.params: dict[str, Any] = declare(self, PARAMETERS, read_only=True)
        pr = self.params
        if capture is None:
            from avr_nodes.assembly import simulator_settings

            capture = simulator_settings(Scenario.load(pr["scenario"]))
        c = {k: capture[k] for k in CAPTURE_KEYS}
        self.space = PoseSpace(int(c["dims"]), (float(c["elevation_min_deg"]), float(c["elevation_max_deg"])))
        self.radius, self.fixed_elevation = float(c["radius"]), float(c["fixed_elevation_deg"])
        self.model_input = ModelInput(int(c["width"]), int(c["height"]), float(c["fov_deg"]),
                                      str(capture.get("encoding", "mono8")))
        try:
            config = load_arm_config(pr["arm_config"])
        except ValueError as err:
            raise ParameterError(f"viewpoint_driver: {err}") from None
        if pr["centre_height"] >= 0:
            from dataclasses import replace

            config = replace(config, centre_height=float(pr["centre_height"]))
        self.arm = ArmKinematics(config)
        self.tolerance = pr["settle_tolerance_rad"] or config.settle_tolerance_rad
        self.names = config.joint_names
        self._q = self.arm.home_q.copy()  # the last commanded solution (the next IK's warm start)
        self._turntable = 0.0
        self._target: np.ndarray | None = None
        self._measured: tuple[int, np.ndarray] | None = None  # (stamp, positions) of the last joint state
        self._info: CameraInfo | None = None
        self._path: list[np.ndarray] = []
        self._settled: np.ndarray | None = None  # measured joints (turntable last) at the last capture
        self.pending: Pending | None = None
        self.captures = 0
        self.errors = ErrorReporter(self)
        self.pub_traj = topics.create_publisher(self, topics.JOINT_TRAJECTORY)
        self.pub_place = topics.create_publisher(self, topics.SIM_PLACE)
        self.pub_image = topics.create_publisher(self, topics.IMAGE)
        self.pub_pose = topics.create_publisher(self, topics.CAMERA_POSE)
        self.pub_joints = topics.create_publisher(self, topics.JOINT_STATES)
        self.pub_markers = topics.create_publisher(self, topics.MARKERS)
        self.pub_travel = topics.create_publisher(self, topics.TRAVEL)
        sensor = qos_profile_sensor_data
        self.subs = [
            topics.create_subscription(self, topics.SIM_RESET, self.on_reset),
            topics.create_subscription(self, topics.MOVE, self.on_move),
            topics.create_subscription(self, topics.NEXT_MOVE, self.on_next_move),
            self.create_subscription(JointState, topics.ROBOT_JOINT_STATES.name, self.on_joint_states, sensor),
            self.create_subscription(Image, topics.CAMERA_IMAGE.name, self.on_image, sensor),
            self.create_subscription(CameraInfo, topics.CAMERA_INFO.name, self.on_camera_info, sensor),
        ]
        self.timer = self.create_timer(0.02, self.check_deadlines)

    def _now(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    def _fail(self, header: Header, message: str) -> None:
        self.pending = None
        self.errors.report(header, f"viewpoint_driver (stamp {cv.stamp_to_ns(header)}): {message}")

    # ------------------------------------------------------------------ requests
    def on_reset(self, msg: String) -> None:
        try:
            req = cv.ResetRequest.from_msg(msg)
            pose = self.space.wrap(np.asarray(req.pose_deg, np.float64).reshape(self.space.dims))
        except ValueError as err:
            self.errors.report(None, f"viewpoint_driver: unreadable reset request: {err}")
            return
        if self.params["place_objects"]:
            self.pub_place.publish(msg)
        self._path = []
        # history-free: every episode starts from the home configuration and the turntable at 0
        self._go(req.header, np.asarray(pose, np.float64), self.arm.home_q, 0.0, reset=True, readers=req.image_readers)

    def on_move(self, msg: Vector3Stamped) -> None:
        if self._target is None:
            self.errors.report(msg.header, "viewpoint_driver: a move before any reset request (no start viewpoint)")
            return
        try:
            action = self.space.check_move(cv.msg_to_move(msg, self.space.dims))
        except ValueError as err:
            self.errors.report(msg.header, f"viewpoint_driver: refused move: {err}")
            return
        self._go(msg.header, np.asarray(self.space.wrap(self._target + action), np.float64), self._q, self._turntable)

    def on_next_move(self, msg: Vector3Stamped) -> None:
        """The policy's proposal: shown as the next planned viewpoint."""
        if self._target is not None and self._path:
            try:
                nxt = self.space.wrap(self._target + cv.msg_to_move(msg, self.space.dims))
            except ValueError:
                return
            self._markers(msg.header, np.asarray(nxt))

    def _full(self, pose: np.ndarray) -> tuple[float, float]:
        return float(pose[0]), float(pose[1]) if self.space.dims == 2 else self.fixed_elevation

    def _go(self, header: Header, pose: np.ndarray, q_start: np.ndarray, turntable: float,
            reset: bool = False, readers: int = 0) -> None:
        if self.pending is not None:
            self.get_logger().warning(f"request {cv.stamp_to_ns(header)} replaces the unfinished "
                                      f"{cv.stamp_to_ns(self.pending.header)}", throttle_duration_sec=LOG_THROTTLE_S)
        az, el = self._full(pose)
        try:
            reach = self.arm.reach(az, el, self.radius, turntable, q_start)
        except Exception as err:  # a degenerate target (vertical optical axis), a kinematics defect
            self._fail(header, f"no arm configuration for viewpoint ({az:.2f}, {el:.2f}) deg: {describe(err)}")
            return
        if not reach.exact:
            self.get_logger().warning(f"viewpoint ({az:.2f}, {el:.2f}) deg at {self.radius:g} m is not reachable: "
                                      f"{reach.note}; going to the nearest reachable viewpoint "
                                      f"({reach.reached[0]:.2f}, {reach.reached[1]:.2f}) deg at {reach.reached[2]:.3f} m")
        start = self._measured[1] if self._measured is not None else np.append(q_start, turntable)
        duration = self.arm.duration(start[:-1], reach.q, float(start[-1]), reach.turntable_rad)
        now = self._now()
        self._target, self._q, self._turntable = pose, reach.q, reach.turntable_rad
        self.pending = Pending(header, reach, pose, now, now + int((duration + self.params["settle_timeout_s"]) * 1e9),
                               now, reset=reset, readers=int(readers))
        self.pub_traj.publish(joint_trajectory_to_msg(self.names, reach.positions, duration, frame_id=frames.BASE))

    # ------------------------------------------------------------------ feedback
    def on_joint_states(self, msg: JointState) -> None:
        try:
            names, q = cv.msg_to_joint_state(msg)
        except cv.ConversionError as err:
            self.get_logger().error(f"joint_states ignored: {err}", throttle_duration_sec=LOG_THROTTLE_S)
            return
        stamp = cv.stamp_to_ns(msg.header)
        pend = self.pending
        missing = [n for n in self.names if n not in names]
        if missing:
            if pend is not None:
                self._fail(pend.header, f"joint_states lack the joints {missing} the arm configuration "
                           f"{self.arm.config.source} commands (they have {list(names)})")
            return
        positions = np.array([q[names.index(n)] for n in self.names])
        previous, self._measured = self._measured, (stamp, positions)
        if pend is None or pend.settled_ns is not None:
            return
        outside = self.arm.within_limits(positions[:-1], tolerance=self.tolerance)
        if outside:
            self._fail(pend.header, f"the arm reports joints outside their limits: {'; '.join(outside)}; check the "
                       f"controller and the URDF's limits ({self.arm.config.urdf})")
            return
        goal = pend.reach.positions
        diff = np.abs(np.arctan2(np.sin(positions - goal), np.cos(positions - goal)))
        still = previous is not None and float(np.max(np.abs(previous[1] - positions))) <= self.tolerance / 10
        if stamp >= pend.earliest_ns and float(np.max(diff)) <= self.tolerance and still:
            pend.settled_ns, pend.joints = stamp, positions
            pend.image_by_ns = self._now() + int(self.params["image_timeout_s"] * 1e9)

    def on_camera_info(self, msg: CameraInfo) -> None:
        self._info = msg

    def on_image(self, msg: Image) -> None:
        pend = self.pending
        if pend is None or pend.settled_ns is None:
            return
        stamp = cv.stamp_to_ns(msg.header)
        if stamp < pend.settled_ns:
            pend.stale.append(stamp)
            return
        if self._info is None:
            self._fail(pend.header, f"no '{topics.CAMERA_INFO.name}' received: the driver needs the camera's "
                       "intrinsics to convert its frames")
            return
        try:
            cam = msg_to_camera_info(self._info)
            frame = cv.msg_to_image(msg)
            image = to_model_input(frame, "mono8" if frame.ndim == 2 else "rgb8",
                                   Intrinsics(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy), self.model_input)
        except ValueError as err:
            self._fail(pend.header, f"camera frame refused: {err}")
            return
        if self._readers_missing(pend):
            return  # a later frame carries the capture
        self._publish(pend, image)

    def _readers_missing(self, pend: Pending) -> bool:
        """An episode's first image waits (at most ``reader_wait_s`` from the reset request, frame by frame) until the
        image publisher has matched the readers the planner counted: a reader in a process not matched yet would
        miss it (volatile) and the episode would stall at its first view. Then it goes anyway, with a warning."""
        matched = self.pub_image.get_subscription_count()
        if matched >= pend.readers:
            return False
        now = self._now()
        if now < pend.sent_ns + int(self.params["reader_wait_s"] * 1e9):
            pend.image_by_ns = max(pend.image_by_ns, now + int(self.params["image_timeout_s"] * 1e9))
            return True
        self.get_logger().warning(f"{matched} of the {pend.readers} avr/image readers the planner counts are matched "
                                  f"{self.params['reader_wait_s']:g} s after the reset request; sending the image "
                                  "anyway", throttle_duration_sec=LOG_THROTTLE_S)
        return False

    def _publish(self, pend: Pending, image: np.ndarray) -> None:
        assert pend.joints is not None
        self.pending = None
        stamp = cv.stamp_to_ns(pend.header)
        az, el, r = self.arm.viewpoint(pend.joints[:-1], float(pend.joints[-1]))  # forward kinematics, measured
        self.pub_pose.publish(cv.viewpoint_to_pose_msg([az, el], cv.make_header(stamp, frames.OBJECT), radius=r))
        self.pub_joints.publish(cv.joint_state_to_msg(self.names, pend.joints, cv.make_header(stamp, frames.BASE)))
        travel = self._travel(pend)
        self.pub_travel.publish(cv.TravelReport(travel.joint_rad, travel.duration_s, cv.make_header(stamp)).to_msg())
        self.pub_image.publish(cv.image_to_msg(image, cv.make_header(stamp, frames.CAMERA_OPTICAL),
                                               encoding=self.model_input.encoding))
        self._path.append(np.array([az, el][: self.space.dims]))
        self.captures += 1
        self._markers(pend.header, None)

    def _travel(self, pend: Pending) -> Travel:
        """The capture's travel (``core.travel``): |delta q| summed over the measured joints between the previous
        capture's settle and this one's (the turntable wrapped), and the measured time from command to settle; a
        reset's is zero (the way to an episode's start is not the policy's)."""
        assert pend.joints is not None and pend.settled_ns is not None
        previous, self._settled = self._settled, pend.joints.copy()
        if pend.reset or previous is None:
            return Travel(0.0, 0.0)
        return Travel(joint_travel(previous[:-1], pend.joints[:-1], float(previous[-1]), float(pend.joints[-1])),
                      max(0.0, (pend.settled_ns - pend.sent_ns) / 1e9))

    def _markers(self, header: Header, next_pose: np.ndarray | None) -> None:
        lo, hi = self.space.elevation_range
        self.pub_markers.publish(viewing_markers(self._path, next_pose, self.radius, header, self.fixed_elevation,
                                                 (float(lo), float(hi))))

    def check_deadlines(self) -> None:
        pend, now = self.pending, self._now()
        if pend is None:
            return
        if pend.settled_ns is None and now > pend.settle_by_ns:
            got = "no joint_states at all" if self._measured is None else \
                f"last measured {np.round(self._measured[1], 3).tolist()}"
            self._fail(pend.header, f"the trajectory was not executed: joints {list(self.names)} did not settle within "
                       f"{self.tolerance:g} rad of {np.round(pend.reach.positions, 3).tolist()} in "
                       f"{(pend.settle_by_ns - pend.sent_ns) / 1e9:.2f} s ({got}); is the arm's controller running "
                       f"and listening on '{topics.JOINT_TRAJECTORY.name}'? (parameter settle_timeout_s)")
        elif pend.settled_ns is not None and now > pend.image_by_ns:
            if pend.stale:
                self._fail(pend.header, f"stale camera frames: {len(pend.stale)} frame(s) on "
                           f"'{topics.CAMERA_IMAGE.name}' stamped up to {(pend.settled_ns - max(pend.stale)) / 1e6:.1f} "
                           f"ms before the arm settled (at {pend.settled_ns}) and none after within "
                           f"{self.params['image_timeout_s']:g} s; does the camera stamp frames with the capture "
                           "time on the same clock?")
            else:
                self._fail(pend.header, f"the camera is silent: no frame on '{topics.CAMERA_IMAGE.name}' within "
                           f"{self.params['image_timeout_s']:g} s after the arm settled; is the camera driver "
                           "running? (parameter image_timeout_s)")


def main(args: Sequence[str] | None = None) -> None:
    """Entry point ``viewpoint_driver``."""
    run_single(ViewpointDriverNode, args)


if __name__ == "__main__":
    main()
