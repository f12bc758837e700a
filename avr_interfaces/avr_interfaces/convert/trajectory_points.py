"""Every point of a ``trajectory_msgs/JointTrajectory``: what a controller executes (the times, the positions and,
when every point gives them, the velocities).

``convert.trajectory.msg_to_joint_trajectory`` reads only the final point (the goal); a controller that plays the
whole trajectory back (avr_sim's stand-in robot) reads :class:`TrajectoryPoints`. Positions are radians, velocities
rad/s, times seconds from the trajectory's start; the times must increase strictly (the first may be 0: the start
state itself). Velocities count only when every point has one per joint (a controller then interpolates cubically);
a trajectory where some points have them and others do not is refused.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from trajectory_msgs.msg import JointTrajectory

from .checks import ConversionError, finite


@dataclass(frozen=True)
class TrajectoryPoints:
    """The joints named, and per point its time (N,), positions (N, n) and velocities (N, n) or None."""

    joint_names: tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None

    @property
    def duration(self) -> float:
        """Seconds from the start to the final point."""
        return float(self.times[-1])


def msg_to_trajectory_points(msg: JointTrajectory) -> TrajectoryPoints:
    """All points of ``msg``, checked: unique joint names, one position per joint at each point, finite values,
    strictly increasing times >= 0, velocities at every point or at none."""
    names = tuple(str(n) for n in msg.joint_names)
    if not names or len(set(names)) != len(names) or not all(names):
        raise ConversionError("joint_names", f"joint names must be unique and non-empty, got {list(names)}")
    if not msg.points:
        raise ConversionError("points", "a trajectory needs at least one point")
    n = len(names)
    times, positions, velocities = [], [], []
    for i, point in enumerate(msg.points):
        q = np.asarray(point.positions, dtype=np.float64)
        if q.shape != (n,):
            raise ConversionError(f"points[{i}].positions", f"must have one value per joint name ({n}), got {q.size}")
        positions.append(finite(q, f"points[{i}].positions"))
        v = np.asarray(point.velocities, dtype=np.float64)
        if v.size not in (0, n):
            raise ConversionError(f"points[{i}].velocities", f"must be empty or one value per joint ({n}), got "
                                  f"{v.size}")
        velocities.append(finite(v, f"points[{i}].velocities"))
        t = point.time_from_start
        times.append(float(t.sec) + float(t.nanosec) * 1e-9)
    t_arr = np.asarray(times, dtype=np.float64)
    if t_arr[0] < 0.0 or np.any(np.diff(t_arr) <= 0.0):
        raise ConversionError("points.time_from_start", f"times must be >= 0 and strictly increasing, got "
                              f"{np.round(t_arr, 6).tolist()[:8]}")
    given = [v.size == n for v in velocities]
    if any(given) and not all(given):
        raise ConversionError("points.velocities", f"velocities must be given at every point or at none (given at "
                              f"{sum(given)} of {len(given)} points)")
    return TrajectoryPoints(names, t_arr, np.stack(positions), np.stack(velocities) if all(given) else None)
