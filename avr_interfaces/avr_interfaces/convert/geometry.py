"""Moves and viewpoints: core degrees <-> ``Vector3Stamped`` moves and ``PoseStamped`` camera poses (radians).

A viewpoint ``[azimuth]`` / ``[azimuth, elevation]`` is the camera on the view sphere of the object frame
``avr_object`` looking at its origin (see :mod:`avr_interfaces.frames`).
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from geometry_msgs.msg import PoseStamped, Vector3Stamped

from .. import frames
from .checks import ConversionError, check_dims, pose_components
from .stamps import StampLike, as_header

MAX_MOVE_RAD = 2.0 * math.pi  # no camera move turns more than a full circle (the core's MAX_MOVE_DEG, 360 deg)


def move_to_msg(action_deg: Sequence[float] | np.ndarray, header: StampLike | None = None) -> Vector3Stamped:
    """A core move ``[d_azimuth]`` or ``[d_azimuth, d_elevation]`` (degrees) as Vector3Stamped (radians)."""
    a = pose_components(action_deg, "move", "1 (d_azimuth) or 2 (d_azimuth, d_elevation) components")
    msg = Vector3Stamped()
    msg.header = as_header(header, frames.OBJECT)
    msg.vector.x = math.radians(float(a[0]))
    msg.vector.y = math.radians(float(a[1])) if a.size == 2 else 0.0
    msg.vector.z = 0.0
    return msg


def msg_to_move(msg: Vector3Stamped, dims: int) -> np.ndarray:
    """A Vector3Stamped move (radians) as a core move of ``dims`` components (degrees)."""
    check_dims(dims)
    x, y, z = float(msg.vector.x), float(msg.vector.y), float(msg.vector.z)  # a few per view: no array checks
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise ConversionError("vector", f"must be finite (no NaN or inf), got {[x, y, z]}")
    if z != 0.0:
        raise ConversionError("vector.z", f"must be 0 (a move has only azimuth and elevation), got {z}")
    if dims == 1 and y != 0.0:
        raise ConversionError("vector.y", f"must be 0 in a 1-D (azimuth only) pose space, got {y} rad")
    if abs(x) > MAX_MOVE_RAD or abs(y) > MAX_MOVE_RAD:
        raise ConversionError("vector", f"move ({x:.6g}, {y:.6g}) rad has a component beyond +-2 pi rad (360 deg): "
                                        "no camera move is that large (degrees for radians? moves are radians in messages)")
    return np.degrees(np.array((x, y)[:dims], dtype=np.float64))


def quat_from_yaw_pitch(yaw: float, pitch: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of R = Rz(yaw) * Ry(pitch)."""
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    return (-sy * sp, cy * sp, sy * cp, cy * cp)


def viewpoint_to_pose_msg(pose_deg: Sequence[float] | np.ndarray, header: StampLike | None = None,
                          radius: float = 1.0, default_elevation_deg: float = 0.0) -> PoseStamped:
    """A viewpoint ``[azimuth]`` / ``[azimuth, elevation]`` (degrees) as the camera pose in ``avr_object``.

    Position ``radius * (cos el cos az, cos el sin az, sin el)``; orientation: camera body frame (x forward)
    looking at the origin, i.e. yaw = az + 180 deg, pitch = el. A 1-D viewpoint uses ``default_elevation_deg``.
    """
    p = pose_components(pose_deg, "pose", "1 (azimuth) or 2 (azimuth, elevation) components")
    if not (math.isfinite(radius) and radius > 0):
        raise ConversionError("radius", f"must be a positive finite distance in metres, got {radius}")
    az = math.radians(float(p[0]))
    el = math.radians(float(p[1]) if p.size == 2 else float(default_elevation_deg))
    msg = PoseStamped()
    msg.header = as_header(header, frames.OBJECT)
    msg.pose.position.x = radius * math.cos(el) * math.cos(az)
    msg.pose.position.y = radius * math.cos(el) * math.sin(az)
    msg.pose.position.z = radius * math.sin(el)
    q = quat_from_yaw_pitch(az + math.pi, el)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = q
    return msg


def pose_msg_to_viewpoint(msg: PoseStamped, dims: int) -> np.ndarray:
    """The viewpoint (degrees; azimuth in [0, 360)) of a camera pose in ``avr_object`` (from its position)."""
    check_dims(dims)
    pos = msg.pose.position
    x, y, z = float(pos.x), float(pos.y), float(pos.z)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise ConversionError("pose.position", f"must be finite (no NaN or inf), got {[x, y, z]}")
    ground = math.hypot(x, y)
    if ground <= 1e-12:
        raise ConversionError("pose.position", f"camera straight above/below the object has no azimuth: {[x, y, z]}")
    az = math.degrees(math.atan2(y, x)) % 360.0
    if az >= 360.0:  # a tiny negative angle rounds up to 360.0
        az = 0.0
    el = math.degrees(math.atan2(z, ground))
    return np.array([az, el][:dims], dtype=np.float64)
