"""The viewpoint driver's moves: from the measured joints to a viewpoint, collision-free and timed. ROS-free.

``ViewMotion.move`` turns a viewpoint into the trajectory the driver commands:

1. the IK goal (``ArmKinematics.reach`` with the planning scene's contacts: inside the joint limits and
   collision-free; a view outside the arm's reachable views, or one it cannot reach safely, is replaced by the
   nearest safe one it reaches, and ``Reach.note`` says why);
2. the arm's path from the measured joints to the goal (``core.motion.MotionPlanner``: the straight joint path when
   it is free, else RRT-Connect), timed within the velocity and acceleration limits, both scaled by
   ``speed_scale``. A goal without a safe path is not taken: the nearest views the arm reaches safely
   (``ArmKinematics.nearby_reaches``, nearest first) are tried in turn, and the first with a safe path is the move
   (``PlannedMove.blocked`` says why the first goal was refused). ``NoSafePath`` when none has one, or when the
   start itself touches something or lies outside the joint limits (no move can help: the message names it);
3. the turntable (when there is one) timed alongside: a rest-to-rest quintic (peak speed 15/8 of the mean) the
   short way round at most at its velocity limit (``turntable_velocity_rad_s`` x ``speed_scale``), over the arm's
   duration, the arm's timing stretched when the turntable needs longer; its column is appended after the arm's.

``camera_path`` gives the camera positions along a trajectory (forward kinematics at every point) in the object
frame, for the markers. ``scaled_motion`` is ``speed_scale`` applied to ``MotionSettings``.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .collision import CollisionChecker
from .kinematics import ArmKinematics, Reach
from .motion import JointTrajectoryPlan, MotionPlanner, NoSafePath
from .planning_scene import MotionSettings

__all__ = ["PlannedMove", "ViewMotion", "camera_path", "scaled_motion", "with_turntable"]

#: a quintic rest-to-rest profile's peak speed, as a multiple of its mean speed
QUINTIC_PEAK = 15.0 / 8.0
#: trajectory points of a move the turntable alone makes (the arm at rest)
TURNTABLE_SAMPLES = 50


def scaled_motion(settings: MotionSettings, speed_scale: float) -> MotionSettings:
    """``settings`` with the velocity scale, the velocity cap and the accelerations times ``speed_scale`` (0, 1]."""
    if not (np.isfinite(speed_scale) and 0.0 < speed_scale <= 1.0):
        raise ValueError(f"speed_scale must be a fraction in (0, 1], got {speed_scale}")
    if speed_scale == 1.0:
        return settings
    return replace(settings, velocity_scale=settings.velocity_scale * speed_scale,
                   max_velocity_rad_s=settings.max_velocity_rad_s * speed_scale,
                   acceleration_rad_s2=tuple(a * speed_scale for a in settings.acceleration_rad_s2))


def _quintic(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s, ds/dtau, d2s/dtau2 of the rest-to-rest quintic 10 t^3 - 15 t^4 + 6 t^5 on [0, 1]."""
    t = np.clip(tau, 0.0, 1.0)
    return (10 * t**3 - 15 * t**4 + 6 * t**5, 30 * t**2 - 60 * t**3 + 30 * t**4, 60 * t - 180 * t**2 + 120 * t**3)


def with_turntable(plan: JointTrajectoryPlan, joint: str, from_rad: float, to_rad: float,
                   velocity_rad_s: float) -> JointTrajectoryPlan:
    """``plan`` (arm joints) with the turntable's column appended: from ``from_rad`` the short way to ``to_rad``
    (the column ends within 2 pi of ``to_rad``'s value, continuous from the start), a quintic over the plan's
    duration; when the turntable needs longer at ``velocity_rad_s``, the arm's timing is stretched to it
    (velocities / k, accelerations / k^2). ``waypoints`` stay the arm's."""
    if not (np.isfinite(velocity_rad_s) and velocity_rad_s > 0):
        raise ValueError(f"turntable velocity must be > 0 rad/s, got {velocity_rad_s}")
    d = float(np.arctan2(np.sin(to_rad - from_rad), np.cos(to_rad - from_rad)))
    need = QUINTIC_PEAK * abs(d) / float(velocity_rad_s)
    times, pos, vel, acc = plan.times, plan.positions, plan.velocities, plan.accelerations
    if need > plan.duration + 1e-12:
        if plan.duration <= 0.0 or len(times) < 2:  # the arm at rest: the turntable's own points
            times = np.linspace(0.0, need, TURNTABLE_SAMPLES)
            pos = np.repeat(plan.positions[-1:], times.size, axis=0)
            vel, acc = np.zeros_like(pos), np.zeros_like(pos)
        else:
            k = need / plan.duration
            times, vel, acc = times * k, vel / k, acc / k**2
    duration = float(times[-1])
    if duration > 0.0:
        s, ds, dds = _quintic(times / duration)
        column = (from_rad + d * s, d * ds / duration, d * dds / duration**2)
    else:
        column = (np.full(times.size, from_rad + d), np.zeros(times.size), np.zeros(times.size))
    return JointTrajectoryPlan((*plan.joint_names, joint), np.asarray(times, np.float64),
                               np.column_stack([pos, column[0]]), np.column_stack([vel, column[1]]),
                               np.column_stack([acc, column[2]]), plan.method, plan.waypoints)


def camera_path(kinematics: ArmKinematics, positions: np.ndarray, object_yaw_deg: float = 0.0) -> np.ndarray:
    """Camera positions (N, 3), metres in the object frame (origin at the hemisphere centre, turned by the
    turntable column, if any, and ``object_yaw_deg``), at each row of ``positions`` (N, joints of
    ``ArmConfig.joint_names``)."""
    cfg = kinematics.config
    n = len(cfg.arm_joints)
    rows = np.asarray(positions, np.float64).reshape(-1, len(cfg.joint_names))
    out = np.empty((len(rows), 3))
    for i, row in enumerate(rows):
        p, _ = kinematics.camera_pose(row[:n])
        yaw = np.radians(object_yaw_deg) + (row[n] if cfg.has_turntable else 0.0)
        c, s = np.cos(yaw), np.sin(yaw)
        d = p - kinematics.centre
        out[i] = (c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2])
    return out


@dataclass(frozen=True)
class PlannedMove:
    """A move to command: where the camera goes (``reach``: the IK goal, its note says why it differs from the
    viewpoint asked for) and the trajectory (``plan``: the joints of ``ArmConfig.joint_names``). ``blocked``: why
    the first goal was refused ('' when its path was safe)."""

    reach: Reach
    plan: JointTrajectoryPlan
    blocked: str = ""

    @property
    def note(self) -> str:
        """Everything that made the camera go elsewhere than asked ('' when it goes there)."""
        return "; ".join(n for n in (self.reach.note, self.blocked) if n)


class ViewMotion:
    """Collision-free timed moves of the arm of ``kinematics`` in its configuration's planning scene (module
    docstring); ``speed_scale`` (0, 1] scales the velocity and acceleration limits (the turntable's too)."""

    def __init__(self, kinematics: ArmKinematics, speed_scale: float = 1.0) -> None:
        cfg = kinematics.config
        self.kinematics = kinematics
        self.checker = CollisionChecker(kinematics, cfg.planning_scene)
        self.settings = scaled_motion(cfg.motion, speed_scale)
        self.planner = MotionPlanner(kinematics, self.checker, self.settings)
        self.turntable_velocity = cfg.turntable_velocity_rad_s * speed_scale

    def _finish(self, reach: Reach, plan: JointTrajectoryPlan, start: np.ndarray, blocked: str) -> PlannedMove:
        cfg = self.kinematics.config
        if cfg.turntable_joint is not None:
            plan = with_turntable(plan, cfg.turntable_joint, float(start[-1]), reach.turntable_rad,
                                  self.turntable_velocity)
        return PlannedMove(reach, plan, blocked)

    def _check_start(self, q: np.ndarray) -> None:
        kin = self.kinematics
        outside = kin.within_limits(q, tolerance=self.settings.limit_tolerance_rad)
        if outside:
            raise NoSafePath(f"the arm's measured start is outside its joint limits: {'; '.join(outside)}")
        hit = self.checker.contacts(np.clip(q, kin.lower, kin.upper))
        if hit:
            raise NoSafePath(f"the arm's measured start touches {', '.join(hit)}: move it clear by hand "
                             "(no move planned from a configuration in collision)")

    def move(self, azimuth_deg: float, elevation_deg: float, radius: float, turntable_rad: float,
             q_seed: np.ndarray | None, start: np.ndarray, vary_elevation: bool = True) -> PlannedMove:
        """The move to the viewpoint (``ArmKinematics.reach``'s arguments: object frame with a turntable at
        ``turntable_rad``, else a cell view) from the measured ``start`` (``ArmConfig.joint_names`` order), the
        IK warm-started at ``q_seed``. NoSafeView / NoSafePath (module docstring) name the cause."""
        kin = self.kinematics
        n = len(kin.config.arm_joints)
        start = np.asarray(start, np.float64)
        q_from = start[:n]
        self._check_start(q_from)
        contacts = self.checker.contacts
        reach = kin.reach(azimuth_deg, elevation_deg, radius, turntable_rad, q_seed, contacts, vary_elevation)
        try:
            return self._finish(reach, self.planner.plan(q_from, reach.q), start, "")
        except NoSafePath as err:
            first = err
        view = reach.commanded
        assert view is not None
        blocked = (f"no safe path to the view ({view[0]:.2f}, {view[1]:.2f}) deg (workcell): {first}")
        for near in kin.nearby_reaches(view, reach.turntable_rad, q_seed, contacts, vary_elevation, reach.target):
            try:
                plan = self.planner.plan(q_from, near.q)
            except NoSafePath:
                continue
            return self._finish(near, plan, start, f"{blocked}; {near.note}")
        raise NoSafePath(f"{blocked}; nor to any of the {kin.config.ik.fallback_views} nearest views the arm reaches "
                         "safely (ik.fallback_views)")
