"""Joint trajectories (``trajectory_msgs/JointTrajectory``, what a ros2_control joint trajectory controller takes)
and camera intrinsics (``sensor_msgs/CameraInfo``): the robot boundary's two non-trivial message families.

Positions are radians (revolute joints; the turntable is one more revolute joint), velocities rad/s, accelerations
rad/s^2, times seconds from the trajectory's start. A trajectory goes out as one point (a goal reached at rest
after a duration) or as a timed multi-point move (:class:`TimedJointTrajectory`, e.g. ``core.motion``'s
``JointTrajectoryPlan``: every point with positions, velocities, accelerations and its time). A camera's
intrinsics go out and come back as :class:`PinholeCamera` (ROS convention: pixel centres at integer coordinates,
so the centre of a W x H image is ((W - 1) / 2, (H - 1) / 2)).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from builtin_interfaces.msg import Duration
from sensor_msgs.msg import CameraInfo
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from .checks import ConversionError, finite
from .stamps import StampLike, as_header


def _duration(seconds: float) -> Duration:
    if not (math.isfinite(seconds) and 0.0 <= seconds < 2**31):
        raise ConversionError("points.time_from_start", f"must be a finite time >= 0 s, got {seconds}")
    ns = int(round(seconds * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _names(names: Sequence[str], field: str) -> list[str]:
    out = [str(n) for n in names]
    if not out or len(set(out)) != len(out) or not all(out):
        raise ConversionError(field, f"joint names must be unique and non-empty, got {out}")
    return out


@runtime_checkable
class TimedJointTrajectory(Protocol):
    """A timed multi-point joint move: N points, each at ``times[i]`` s from the start (increasing) with
    ``positions`` / ``velocities`` / ``accelerations`` (N, n) of the ``joint_names`` (n)."""

    @property
    def joint_names(self) -> Sequence[str]: ...

    @property
    def times(self) -> np.ndarray: ...

    @property
    def positions(self) -> np.ndarray: ...

    @property
    def velocities(self) -> np.ndarray: ...

    @property
    def accelerations(self) -> np.ndarray: ...


def timed_trajectory_to_msg(plan: TimedJointTrajectory, header: StampLike | None = None,
                            frame_id: str = "") -> JointTrajectory:
    """Every point of ``plan``: positions, velocities, accelerations and time_from_start (times >= 0 and strictly
    increasing; the first may be 0, the start state). The header's stamp is the start time (0: at once)."""
    joint_names = _names(plan.joint_names, "joint_names")
    n = len(joint_names)
    times = finite(np.asarray(plan.times, dtype=np.float64).reshape(-1), "points.time_from_start")
    if times.size == 0:
        raise ConversionError("points", "a trajectory needs at least one point")
    if times[0] < 0.0 or np.any(np.diff(times) <= 0.0):
        raise ConversionError("points.time_from_start", f"times must be >= 0 and strictly increasing, got "
                              f"{np.round(times, 6).tolist()[:8]}")
    columns = []
    for what, values in (("positions", plan.positions), ("velocities", plan.velocities),
                         ("accelerations", plan.accelerations)):
        a = np.asarray(values, dtype=np.float64)
        if a.shape != (times.size, n):
            raise ConversionError(f"points.{what}", f"must be one row per point and one value per joint "
                                  f"({times.size}, {n}), got {a.shape}")
        columns.append(finite(a, f"points.{what}"))
    msg = JointTrajectory()
    msg.header = as_header(header, frame_id)
    msg.joint_names = joint_names
    points = []
    for i, t in enumerate(times):
        point = JointTrajectoryPoint()
        point.positions = columns[0][i].tolist()
        point.velocities = columns[1][i].tolist()
        point.accelerations = columns[2][i].tolist()
        point.time_from_start = _duration(float(t))
        points.append(point)
    msg.points = points
    return msg


def joint_trajectory_to_msg(names: Sequence[str] | TimedJointTrajectory,
                            positions_rad: Sequence[float] | np.ndarray | None = None, duration_s: float | None = None,
                            header: StampLike | None = None, frame_id: str = "") -> JointTrajectory:
    """A one-point trajectory: reach ``positions_rad`` (one per named joint) ``duration_s`` after the start, at rest
    (zero velocities). Given a :class:`TimedJointTrajectory` instead of the names, every point of it
    (:func:`timed_trajectory_to_msg`). The header's stamp is the start time (0: at once, as a controller reads it)."""
    if isinstance(names, TimedJointTrajectory):
        return timed_trajectory_to_msg(names, header, frame_id)
    if positions_rad is None or duration_s is None:
        raise ConversionError("points", "a one-point trajectory needs the positions and the duration")
    joint_names = _names(names, "joint_names")
    q = np.asarray(positions_rad, dtype=np.float64).reshape(-1)
    if q.shape != (len(joint_names),):
        raise ConversionError("points.positions", f"must have one value per joint ({len(joint_names)}), got {q.shape}")
    finite(q, "points.positions")
    msg = JointTrajectory()
    msg.header = as_header(header, frame_id)
    msg.joint_names = joint_names
    point = JointTrajectoryPoint()
    point.positions = q.tolist()
    point.velocities = [0.0] * q.size
    point.time_from_start = _duration(float(duration_s))
    msg.points = [point]
    return msg


def msg_to_joint_trajectory(msg: JointTrajectory) -> tuple[tuple[str, ...], np.ndarray, float]:
    """(joint names, final positions in radians, seconds from the start to the final point) of a trajectory."""
    names = tuple(_names(msg.joint_names, "joint_names"))
    if not msg.points:
        raise ConversionError("points", "a trajectory needs at least one point")
    last = msg.points[-1]
    q = np.asarray(last.positions, dtype=np.float64)
    if q.shape != (len(names),):
        raise ConversionError("points.positions", f"must have one value per joint name ({len(names)}), got {q.size}")
    t = last.time_from_start
    return names, finite(q, "points.positions"), float(t.sec) + float(t.nanosec) * 1e-9


@dataclass(frozen=True)
class PinholeCamera:
    """Image size (pixels) and intrinsics (focal lengths and principal point, pixels) of a camera."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_fov(cls, width: int, height: int, vertical_fov_deg: float) -> PinholeCamera:
        """Square pixels, principal point in the image centre, the given vertical field of view."""
        f = (height / 2.0) / math.tan(math.radians(vertical_fov_deg) / 2.0)
        return cls(int(width), int(height), f, f, (width - 1) / 2.0, (height - 1) / 2.0)


def camera_info_to_msg(camera: PinholeCamera, header: StampLike | None = None, frame_id: str = "") -> CameraInfo:
    """CameraInfo of an undistorted pinhole camera (plumb_bob with zero distortion)."""
    msg = CameraInfo()
    msg.header = as_header(header, frame_id)
    msg.width, msg.height = int(camera.width), int(camera.height)
    msg.distortion_model = "plumb_bob"
    msg.d = [0.0] * 5
    msg.k = [camera.fx, 0.0, camera.cx, 0.0, camera.fy, camera.cy, 0.0, 0.0, 1.0]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [camera.fx, 0.0, camera.cx, 0.0, 0.0, camera.fy, camera.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


def msg_to_camera_info(msg: CameraInfo) -> PinholeCamera:
    """The pinhole intrinsics of a CameraInfo; refuses a zero size, non-finite intrinsics, a non-positive focal
    length, a principal point outside the image or distortion."""
    if msg.width <= 0 or msg.height <= 0:
        raise ConversionError("width", f"camera size must be positive, got {msg.width}x{msg.height}")
    k = finite(np.asarray(msg.k, dtype=np.float64), "k")
    if k.shape != (9,) or k[0] <= 0 or k[4] <= 0:
        raise ConversionError("k", f"needs positive focal lengths k[0], k[4], got {k.tolist()}")
    if not (-0.5 <= k[2] <= msg.width - 0.5 and -0.5 <= k[5] <= msg.height - 0.5):
        raise ConversionError("k", f"the principal point (k[2], k[5]) = ({k[2]:.6g}, {k[5]:.6g}) lies outside the "
                              f"{msg.width}x{msg.height} image")
    if np.any(np.abs(np.asarray(msg.d, dtype=np.float64)) > 1e-9):
        raise ConversionError("d", f"distortion {list(msg.d)} is not supported: publish a rectified image "
                              "(image_rect) and its CameraInfo")
    return PinholeCamera(int(msg.width), int(msg.height), float(k[0]), float(k[4]), float(k[2]), float(k[5]))
