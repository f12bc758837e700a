"""Travel as the arm sees it (the paper's future work, action costs): the joint-space travel and the
duration of each executed move. ROS-free.

A camera move between two viewpoints is executed by the arm and the turntable of an arm configuration
(``core.arm_config``, ``core.kinematics.ArmKinematics.reach``: the arm serves its azimuth sector, the turntable
turns the object for targets outside it). Its **travel** is the sum over the joints of ``|delta q|`` in radians,
the seven arm joints and the turntable (wrapped to [0, pi]) included; its **duration** (seconds) is that of the
joint-space move at the configured velocity limits (the slowest joint decides, ``ArmKinematics.duration``).

:class:`ArmTravel` follows one episode: ``start(pose)`` puts the arm at the start viewpoint (from its home
configuration, no travel counted), ``move_to(pose)`` reaches the next executed pose from the current
configuration and returns its :class:`Travel`. A pose is ``[azimuth]`` (1-D: at the scenario's fixed elevation)
or ``[azimuth, elevation]``, degrees, in the object frame; the camera distance is the scenario's radius. For an arm
without a turntable (``ArmConfig.turntable_joint`` None) ``ArmKinematics.reach`` takes a pose as a cell view
(workcell frame: the object-frame pose plus the object's yaw) and the travel sums the arm joints only; a caller
that knows the yaw gives cell views.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .kinematics import ArmKinematics

__all__ = ["ArmTravel", "ExpectedTravel", "Travel", "TravelModel", "joint_travel"]


@dataclass(frozen=True)
class Travel:
    """One executed move: joint-space travel (rad, sum over the joints, turntable included) and duration (s)."""

    joint_rad: float
    duration_s: float


@runtime_checkable
class TravelModel(Protocol):
    """What an environment needs to report travel (``core.episode.RenderEnvironment(travel=...)``)."""

    def start(self, pose: np.ndarray) -> None: ...

    def move_to(self, pose: np.ndarray) -> Travel: ...


def joint_travel(q_from: np.ndarray, q_to: np.ndarray, turntable_from: float, turntable_to: float) -> float:
    """Sum over the arm joints of ``|delta q|`` plus the turntable's turn (wrapped to [0, pi]), radians."""
    arm = float(np.sum(np.abs(np.asarray(q_to, np.float64) - np.asarray(q_from, np.float64))))
    d = float(turntable_to) - float(turntable_from)
    return arm + abs(float(np.arctan2(np.sin(d), np.cos(d))))


class ArmTravel:
    """The travel of an episode's executed moves on the arm of ``kinematics`` (see the module docstring)."""

    def __init__(self, kinematics: ArmKinematics, radius: float, fixed_elevation_deg: float) -> None:
        if not (np.isfinite(radius) and radius > 0):
            raise ValueError(f"radius must be > 0 m, got {radius}")
        self.kinematics = kinematics
        self.radius = float(radius)
        self.fixed_elevation_deg = float(fixed_elevation_deg)
        self.q = kinematics.home_q.copy()
        self.turntable_rad = 0.0
        self._pose = np.zeros(1)

    def _angles(self, pose: np.ndarray) -> tuple[float, float]:
        p = np.asarray(pose, dtype=np.float64).reshape(-1)
        return float(p[0]), float(p[1]) if p.size > 1 else self.fixed_elevation_deg

    def start(self, pose: np.ndarray) -> None:
        """The arm at the viewpoint ``pose`` from its home configuration (the episode's first view; no travel)."""
        self.q, self.turntable_rad = self.kinematics.home_q.copy(), 0.0
        self._pose = np.asarray(pose, dtype=np.float64).reshape(-1).copy()
        az, el = self._angles(pose)
        r = self.kinematics.reach(az, el, self.radius, self.turntable_rad, self.q)
        self.q, self.turntable_rad = r.q, r.turntable_rad

    def _reach(self, pose: np.ndarray) -> tuple[Travel, np.ndarray, float]:
        az, el = self._angles(pose)
        r = self.kinematics.reach(az, el, self.radius, self.turntable_rad, self.q)
        travel = Travel(joint_travel(self.q, r.q, self.turntable_rad, r.turntable_rad),
                        self.kinematics.duration(self.q, r.q, self.turntable_rad, r.turntable_rad))
        return travel, r.q, r.turntable_rad

    def move_to(self, pose: np.ndarray) -> Travel:
        """Reach ``pose`` from the current configuration; the move's travel and duration."""
        travel, self.q, self.turntable_rad = self._reach(pose)
        self._pose = np.asarray(pose, dtype=np.float64).reshape(-1).copy()
        return travel

    def preview(self, move: np.ndarray) -> Travel:
        """The travel of the move ``move`` (degrees) from the current pose, without making it (no noise)."""
        m = np.asarray(move, dtype=np.float64).reshape(-1)
        return self._reach(self.pose + m)[0]

    @property
    def pose(self) -> np.ndarray:
        """The viewpoint last asked for (``start`` / ``move_to``; object frame, degrees)."""
        return self._pose.copy()


class ExpectedTravel:
    """The travel a policy expects of candidate moves (``policy.info_gain_cost``): the arm of ``travel`` put at
    the belief's pose estimate (of the most probable class; from its home configuration, as ``ArmTravel.start``),
    then each move reached from there (``ArmTravel.preview``). A policy sees the belief, not the arm's joints,
    so this is an estimate: the arm's actual configuration (its turntable angle, the redundant joints) depends
    on the episode's history."""

    def __init__(self, travel: ArmTravel) -> None:
        self.travel = travel

    def __call__(self, pose_estimate: np.ndarray, moves: np.ndarray) -> np.ndarray:
        self.travel.start(pose_estimate)
        m = np.asarray(moves, dtype=np.float64)
        return np.array([self.travel.preview(a).joint_rad for a in m.reshape(len(m), -1)])
