"""``viewpoint_driver``: the bridge from the planner's viewpoint moves to a real arm's standard interfaces.

For each capture request (``avr/sim/reset``: the episode's start viewpoint; ``avr/move``: a relative move, degrees
in the object frame) it computes the target viewpoint (``PoseSpace.wrap``), the arm joints (and turntable angle) by
inverse kinematics from the arm's URDF (``core.kinematics``, ``core.arm_config``), inside the joint limits and
collision-free, plans the move from the measured joints (``core.viewpoint_motion``: straight or RRT-Connect, timed
within the limits x ``speed_scale``) and publishes it as a multi-point ``JointTrajectory`` (also on
``avr/trajectory_preview``, its camera path on ``avr/markers``). It waits until ``joint_states`` settle, takes the
first ``camera/image_raw`` frame stamped at or after the settle time, converts it by the last plausible
``camera/camera_info`` to the model's input (``core.camera_input``) and publishes the capture as the simulator node
does (without a turntable ``avr/allowed_moves`` first, then ``avr/image``, ``avr/camera_pose`` from forward
kinematics of the measured joints, ``avr/joint_states``, ``avr/travel``), all with the request's stamp. Joint states
without the commanded joints, bad frames and bad CameraInfo are dropped and counted (``dropped``); a timeout, a
silent camera, stale frames or no safe view are errors on ``avr/errors`` with the request's stamp.

A viewpoint the arm cannot reach safely is replaced by the nearest one it reaches (logged; the camera pose says
where the camera went). ``dry_run``: every move is planned and previewed, the arm is not commanded, the request is
answered with an error saying "dry run". Without a turntable the views are cell views (workcell frame); with
``place_objects`` (simulation) the reset is forwarded to ``avr/sim/place`` with ``object_yaw_deg`` = home azimuth
minus the requested azimuth, on a real cell the yaw is 0. docs/your-arm.md has the whole contract. No pybullet, no
simulation package.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from geometry_msgs.msg import Vector3Stamped
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Header, String

from avr_interfaces import conversions as cv
from avr_interfaces import frames, topics
from avr_interfaces.convert.markers import trajectory_markers, viewing_markers
from avr_interfaces.convert.trajectory import joint_trajectory_to_msg, msg_to_camera_info
from avr_nodes.core.arm_config import DEFAULT_ARM, load_arm_config
from avr_nodes.core.camera_input import Intrinsics, ModelInput, check_intrinsics, to_model_input
from avr_nodes.core.kinematics import ArmKinematics, IKFailed, Reach
from avr_nodes.core.motion import NoSafePath
from avr_nodes.core.params import Param, ParameterError
from avr_nodes.core.scenario import Scenario
from avr_nodes.core.travel import Travel, joint_travel
from avr_nodes.core.types import PoseSpace
from avr_nodes.core.viewpoint_motion import PlannedMove, ViewMotion, camera_path
from avr_nodes.core.views import FLAT_ANY_ELEVATION, FLAT_EVERY_AZIMUTH, ViewLimits

from .common import LOG_THROTTLE_S, ErrorReporter, clip, declare, describe, run_single, scenario_param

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
    Param("place_objects", False, "simulator only: forward each reset request to avr/sim/place (without a "
          "turntable with the object's yaw: the episode starts at the home view)"),
    Param("dry_run", False, "plan every move and publish it on avr/trajectory_preview and avr/markers without "
          "commanding the arm; each request is answered with an error saying 'dry run' (no capture)"),
    Param("speed_scale", 1.0, "fraction of the velocity and acceleration limits (arm and turntable) the moves are "
          "timed with, e.g. 0.1 for a first motion on hardware", lo=0.01, hi=1.0),
)

#: the capture settings read from the scenario (the names of avr_nodes.assembly.simulator_settings)
CAPTURE_KEYS = ("dims", "width", "height", "fov_deg", "radius", "fixed_elevation_deg", "elevation_min_deg",
                "elevation_max_deg")


@dataclass
class Pending:
    """One capture request on its way: the goal, and what has been seen of it."""

    header: Header
    reach: Reach
    target_pose: np.ndarray  # the commanded viewpoint (object frame, the pose space's dims)
    goal: np.ndarray  # the trajectory's final point (ArmConfig.joint_names order)
    sent_ns: int
    settle_by_ns: int  # deadline of the motion
    earliest_ns: int  # the controller cannot be there before this
    settled_ns: int | None = None
    image_by_ns: int = 0
    stale: list[int] = field(default_factory=list)  # stamps of frames older than the settle time
    bad_frames: int = 0  # frames dropped while waiting for the capture (wrong size or encoding, no intrinsics)
    bad_frame: str = ""  # why the last of them was dropped
    foreign: int = 0  # joint_states dropped while waiting (without the commanded joints: another publisher's)
    foreign_names: list[str] = field(default_factory=list)  # the joint names the last of them had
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
            config = replace(config, centre_height=float(pr["centre_height"]))
        try:
            self.arm = ArmKinematics(config)
            self.motion = ViewMotion(self.arm, float(pr["speed_scale"]))
        except (IKFailed, ValueError) as err:
            raise ParameterError(f"viewpoint_driver: arm configuration {config.source}: {err}") from None
        self.tolerance = pr["settle_tolerance_rad"] or config.settle_tolerance_rad
        self.names = config.joint_names
        self.n_arm = len(config.arm_joints)
        self.turntable = config.has_turntable
        self._q = self.arm.home_q.copy()  # the last commanded solution (the next IK's warm start)
        self._turntable = 0.0
        self._yaw = 0.0  # without a turntable: the object's yaw in the workcell (cell view = object pose + yaw)
        self._cell: np.ndarray | None = None  # without a turntable: the commanded cell view (the pose space's dims)
        self._target: np.ndarray | None = None
        self._measured: tuple[int, np.ndarray] | None = None  # (stamp, positions) of the last joint state
        self._camera: Intrinsics | None = None  # the last plausible camera_info's intrinsics
        self._camera_refused = ""  # why the last camera_info was dropped (named when no good one came)
        self._path: list[np.ndarray] = []
        self._camera_path = np.zeros((0, 3))  # the camera along the last planned trajectory (object frame, m)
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
        self.pub_preview = topics.create_publisher(self, topics.TRAJECTORY_PREVIEW)
        #: with a turntable: the scenario's view limits (object frame; None: every view), kept like the simulator's
        self.scenario_limits: ViewLimits | None = None
        limited = any(k in capture for k in ("view_azimuth_sectors", "view_elevation_band"))
        given = ViewLimits.from_flat(capture.get("view_azimuth_sectors", FLAT_EVERY_AZIMUTH),
                                     capture.get("view_elevation_band", FLAT_ANY_ELEVATION)) if limited else None
        reach = config.view_limits()
        if limited and self.turntable:
            self.scenario_limits = given
        elif given is not None and (given.azimuth_deg != reach.azimuth_deg or given.elevation_deg not in
                                    (None, reach.elevation_deg)):  # the planner sets the arm's own: no warning
            self.get_logger().warning("the scenario limits the views (view_azimuth_sectors / view_elevation_band): "
                                      "an arm without a turntable visits the views its configuration reaches "
                                      f"({config.source}: reach.azimuth_deg, reach.elevation_deg) instead")
        self.pub_allowed = topics.create_publisher(self, topics.ALLOWED_MOVES) \
            if not self.turntable or self.scenario_limits is not None else None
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
        self._yaw = 0.0
        if self.params["place_objects"]:
            if self.turntable:
                self.pub_place.publish(msg)
            else:
                self._yaw = self._placement_yaw(np.asarray(pose, np.float64))
                self.pub_place.publish(replace(req, object_yaw_deg=self._yaw).to_msg())
        self._path = []
        # history-free: every episode starts from the home configuration and the turntable at 0
        self._go(req.header, np.asarray(pose, np.float64), self.arm.home_q, 0.0, reset=True, readers=req.image_readers)

    def _placement_yaw(self, pose: np.ndarray) -> float:
        """The object's yaw (degrees, in (-180, 180]) that puts the requested object-frame start pose at the home
        azimuth of the arm (a reachable cell view): home - requested azimuth."""
        d = float(self.arm.config.home_azimuth_deg) - float(pose[0])
        return float(-np.mod(-d + 180.0, 360.0) + 180.0)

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

    def _object_view(self, view: Sequence[float]) -> tuple[float, float, float]:
        """A workcell (azimuth, elevation, radius) without a turntable as the object frame sees it (minus the yaw);
        with a turntable ``view`` is already in the object frame."""
        if self.turntable:
            return float(view[0]), float(view[1]), float(view[2])
        return float(np.mod(view[0] - self._yaw, 360.0)), float(view[1]), float(view[2])

    def _go(self, header: Header, pose: np.ndarray, q_start: np.ndarray, turntable: float,
            reset: bool = False, readers: int = 0) -> None:
        if self.pending is not None:
            self.get_logger().warning(f"request {cv.stamp_to_ns(header)} replaces the unfinished "
                                      f"{cv.stamp_to_ns(self.pending.header)}", throttle_duration_sec=LOG_THROTTLE_S)
            self.pending = None
        if self.scenario_limits is not None and not bool(self.scenario_limits.contains(pose)[0]):
            near = self.scenario_limits.nearest(pose)
            if self.space.dims == 2:
                near[1] = np.clip(near[1], *self.scenario_limits.band(self.space))
            self.get_logger().warning(f"viewpoint {np.round(pose, 2).tolist()} deg is outside the scenario's view "
                                      f"limits: the nearest allowed {np.round(near, 2).tolist()} deg instead")
            pose = near
        az, el = self._full(pose)
        cell_az = az if self.turntable else float(np.mod(az + self._yaw, 360.0))
        start = self._measured[1].copy() if self._measured is not None else \
            (np.append(q_start, turntable) if self.turntable else np.array(q_start, np.float64))
        n = self.n_arm
        outside = self.arm.within_limits(start[:n], tolerance=self.tolerance)
        if outside:
            self._fail(header, self._outside_text(outside))
            return
        start[:n] = np.clip(start[:n], self.arm.lower, self.arm.upper)  # on a limit up to the settle tolerance
        try:
            move = self.motion.move(cell_az, el, self.radius, turntable, q_start, start,
                                    vary_elevation=self.space.dims == 2)
        except (IKFailed, NoSafePath) as err:  # no safe view near it, or no safe path to any: nothing is sent
            self._fail(header, f"no safe move to viewpoint ({az:.2f}, {el:.2f}) deg at {self.radius:g} m, nothing "
                       f"sent: {err}")
            return
        except Exception as err:  # a degenerate target (vertical optical axis), a kinematics defect
            self._fail(header, f"no arm configuration for viewpoint ({az:.2f}, {el:.2f}) deg: {describe(err)}")
            return
        reach, plan = move.reach, move.plan
        reached = self._object_view(reach.reached)
        if move.note:
            self.get_logger().warning(f"viewpoint ({az:.2f}, {el:.2f}) deg at {self.radius:g} m is not reachable: "
                                      f"{move.note}; going to the nearest reachable viewpoint "
                                      f"({reached[0]:.2f}, {reached[1]:.2f}) deg at {reached[2]:.3f} m")
        if self.turntable:
            self._target = pose
        else:  # the camera goes to the commanded cell view: the next move starts there
            assert reach.commanded is not None
            self._cell = np.array([reach.commanded[0], reach.commanded[1]][: self.space.dims])
            self._target = np.array([self._object_view(reach.commanded)[0], reach.commanded[1]][: self.space.dims])
        self._q, self._turntable = reach.q, reach.turntable_rad
        traj = joint_trajectory_to_msg(plan, frame_id=frames.BASE)
        self.pub_preview.publish(traj)
        self._camera_path = camera_path(self.arm, plan.positions, self._yaw)
        self._markers(header, None)
        if self.params["dry_run"]:
            self._dry(header, (az, el), reached, move)
            return
        now = self._now()
        deadline = now + int((plan.duration + self.params["settle_timeout_s"]) * 1e9)
        self.pending = Pending(header, reach, self._target, plan.positions[-1].copy(), now, deadline, now,
                               reset=reset, readers=int(readers))
        self.pub_traj.publish(traj)

    def _dry(self, header: Header, asked: tuple[float, float], reached: tuple[float, float, float],
             move: PlannedMove) -> None:
        """Dry run: the planned move was previewed, the arm is not commanded; the request gets an error."""
        plan = move.plan
        text = (f"dry run: the move to viewpoint ({asked[0]:.2f}, {asked[1]:.2f}) deg was planned ({plan.method}, "
                f"{len(plan.times)} points, {plan.duration:.2f} s, to ({reached[0]:.2f}, {reached[1]:.2f}) deg at "
                f"{reached[2]:.3f} m) and published on '{topics.TRAJECTORY_PREVIEW.name}' and '{topics.MARKERS.name}'; "
                "the arm was not commanded, so there is no capture (parameter dry_run)")
        self.get_logger().info(text)
        self._fail(header, text)

    # ------------------------------------------------------------------ feedback
    def on_joint_states(self, msg: JointState) -> None:
        try:
            names, q = cv.msg_to_joint_state(msg)
        except cv.ConversionError as err:
            self.errors.drop("bad_joint_states", f"unreadable joint_states dropped: {err}")
            return
        stamp = cv.stamp_to_ns(msg.header)
        pend = self.pending
        missing = [n for n in self.names if n not in names]
        if missing:  # another publisher's (another arm, a tool): dropped, the arm's own ones settle the move
            if pend is not None:
                pend.foreign += 1
                pend.foreign_names = [clip(n) for n in names[:16]]
            self.errors.drop("foreign_joint_states", f"joint_states without the joints {missing} the arm "
                             f"configuration {self.arm.config.source} commands dropped (they have "
                             f"{[clip(n) for n in names[:16]]})")
            return
        positions = np.array([q[names.index(n)] for n in self.names])
        previous, self._measured = self._measured, (stamp, positions)
        if pend is None or pend.settled_ns is not None:
            return
        outside = self.arm.within_limits(positions[: self.n_arm], tolerance=self.tolerance)
        if outside:
            self._fail(pend.header, self._outside_text(outside))
            return
        goal = pend.goal
        diff = np.abs(np.arctan2(np.sin(positions - goal), np.cos(positions - goal)))
        still = previous is not None and float(np.max(np.abs(previous[1] - positions))) <= self.tolerance / 10
        if stamp >= pend.earliest_ns and float(np.max(diff)) <= self.tolerance and still:
            pend.settled_ns, pend.joints = stamp, positions
            pend.image_by_ns = self._now() + int(self.params["image_timeout_s"] * 1e9)

    def _outside_text(self, outside: list[str]) -> str:
        return (f"the arm reports joints outside their limits: {'; '.join(outside)}; check the controller and the "
                f"URDF's limits ({self.arm.config.urdf})")

    def on_camera_info(self, msg: CameraInfo) -> None:
        """Keeps the intrinsics when they are plausible for the model (``core.camera_input.check_intrinsics``);
        a bad CameraInfo is dropped (counted ``camera_info``, a throttled warning) and the last good one stays."""
        try:
            cam = msg_to_camera_info(msg)
            camera = Intrinsics(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy)
            check_intrinsics(camera, self.model_input)
        except ValueError as err:
            self._camera_refused = clip(str(err), 400)
            kept = "the last good one kept" if self._camera is not None else "no good one yet"
            self.errors.drop("camera_info", f"'{topics.CAMERA_INFO.name}' dropped ({kept}): {self._camera_refused}")
            return
        self._camera = camera

    def _drop_frame(self, pend: Pending, why: str) -> None:
        """A frame that cannot carry the capture: counted (``camera_frame``), logged throttled; the next one may."""
        pend.bad_frames += 1
        pend.bad_frame = clip(why, 400)
        self.errors.drop("camera_frame", f"camera frame dropped, waiting for the next one: {pend.bad_frame}")

    def on_image(self, msg: Image) -> None:
        pend = self.pending
        if pend is None or pend.settled_ns is None:
            return
        stamp = cv.stamp_to_ns(msg.header)
        if stamp < pend.settled_ns:
            pend.stale.append(stamp)
            return
        if self._camera is None:
            refused = f" (the last one was dropped: {self._camera_refused})" if self._camera_refused else ""
            self._drop_frame(pend, f"no valid '{topics.CAMERA_INFO.name}' received{refused}: the driver needs the "
                             "camera's intrinsics to convert its frames")
            return
        try:
            frame = cv.msg_to_image(msg)
            image = to_model_input(frame, "mono8" if frame.ndim == 2 else "rgb8", self._camera, self.model_input)
        except ValueError as err:
            self._drop_frame(pend, f"frame {stamp} on '{topics.CAMERA_IMAGE.name}': {err}")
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
        # forward kinematics of the measured joints
        if self.turntable:
            az, el, r = self.arm.viewpoint(pend.joints[: self.n_arm], float(pend.joints[-1]))
            if self.pub_allowed is not None and self.scenario_limits is not None:  # before the image, its stamp
                allowed = self.scenario_limits.moves_from(pend.target_pose, self.space)
                self.pub_allowed.publish(cv.AllowedMoves.from_dict(allowed.to_dict(), cv.make_header(stamp)).to_msg())
        else:
            az, el, r = self._object_view(self.arm.cell_view(pend.joints))
            if self.pub_allowed is not None and self._cell is not None:  # before the image, with its stamp
                allowed = self.arm.limits.moves_from(self._cell, self.space)
                self.pub_allowed.publish(cv.AllowedMoves.from_dict(allowed.to_dict(), cv.make_header(stamp)).to_msg())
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
        n = self.n_arm
        table = (float(previous[-1]), float(pend.joints[-1])) if self.turntable else (0.0, 0.0)
        return Travel(joint_travel(previous[:n], pend.joints[:n], *table),
                      max(0.0, (pend.settled_ns - pend.sent_ns) / 1e9))

    def _markers(self, header: Header, next_pose: np.ndarray | None) -> None:
        """The viewing markers and the camera's path along the last planned trajectory, in one (latched) array."""
        lo, hi = self.space.elevation_range
        out = viewing_markers(self._path, next_pose, self.radius, header, self.fixed_elevation, (float(lo), float(hi)))
        out.markers.extend(trajectory_markers(self._camera_path, header).markers)
        self.pub_markers.publish(out)

    def check_deadlines(self) -> None:
        pend, now = self.pending, self._now()
        if pend is None:
            return
        if pend.settled_ns is None and now > pend.settle_by_ns:
            got = "no joint_states at all" if self._measured is None else \
                f"last measured {np.round(self._measured[1], 3).tolist()}"
            if pend.foreign:
                got += (f"; {pend.foreign} joint_states of other joints dropped (the last had {pend.foreign_names}): "
                        "another publisher on 'joint_states'?")
            self._fail(pend.header, f"the trajectory was not executed: joints {list(self.names)} did not settle within "
                       f"{self.tolerance:g} rad of {np.round(pend.goal, 3).tolist()} in "
                       f"{(pend.settle_by_ns - pend.sent_ns) / 1e9:.2f} s ({got}); is the arm's controller running "
                       f"and listening on '{topics.JOINT_TRAJECTORY.name}'? (parameter settle_timeout_s)")
        elif pend.settled_ns is not None and now > pend.image_by_ns:
            if pend.bad_frames:
                self._fail(pend.header, f"no usable camera frame on '{topics.CAMERA_IMAGE.name}' within "
                           f"{self.params['image_timeout_s']:g} s after the arm settled: {pend.bad_frames} frame(s) "
                           f"dropped, the last because: {pend.bad_frame} (parameter image_timeout_s)")
            elif pend.stale:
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
