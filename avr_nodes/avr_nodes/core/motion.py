"""Collision-free, timed joint motion of the arm: the straight joint path when it is free, else a path from
OMPL's RRT-Connect, shortened, every segment re-checked, then timed within the joint velocity and acceleration
limits by toppra into a multi-point trajectory. ROS-free.

The geometric path is a polyline in joint space. ``interpolation: linear`` (the default) times every segment on
its own, from rest to rest: the arm moves exactly along the checked segments and stops at each waypoint (a
straight move has one segment). ``spline`` times one smooth curve through the waypoints (no stops); its sampled
points and the chords between them are checked again, and a curve that touches something falls back to the
polyline. The trajectory is sampled at ``samples`` instants plus every waypoint's, so the straight chord between
two consecutive points lies on one checked segment in linear mode; the planner checks every chord once more.

Reproducible: OMPL's random streams are seeded from ``MotionSettings.seed`` before every plan (OMPL's RNG has one
process-wide seed generator; re-seeding it makes each new planner draw the same streams), and the shortcuts are
step-bounded, not time-bounded. A plan that finishes within the time budget is the same plan for the same seed.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import toppra
import toppra.algorithm as toppra_algorithm
import toppra.constraint as toppra_constraint
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou
from toppra.exceptions import ToppraError

from .collision import CollisionChecker
from .planning_scene import MotionSettings

if TYPE_CHECKING:
    from .kinematics import ArmKinematics

#: toppra reports a failed parametrisation as a warning before returning None; the planner says it itself
logging.getLogger("toppra").setLevel(logging.ERROR)

_REST = 1e-9  # rad: a move shorter than this is no move
#: the spline is timed against this share of the limits: toppra meets them at its gridpoints, a curve's samples
#: between them may exceed them by ~0.1 %
SPLINE_LIMIT_SHARE = 0.99


class NoSafePath(RuntimeError):
    """No collision-free path between the two configurations (the message names the contact or the reason)."""


@dataclass(frozen=True, eq=False)
class JointTrajectoryPlan:
    """A timed move of the arm joints: N points (times from 0, s), each with positions, velocities and
    accelerations (rad, rad/s, rad/s^2); ``waypoints`` are the vertices of the collision-checked path. At a point
    where the arm is at rest (the start, the end, each waypoint in linear mode) velocity and acceleration are 0:
    the profile switches there from braking to starting. A move of no length is one point."""

    joint_names: tuple[str, ...]
    times: np.ndarray  # (N,)
    positions: np.ndarray  # (N, n)
    velocities: np.ndarray  # (N, n)
    accelerations: np.ndarray  # (N, n)
    method: str  # "straight" or "rrtconnect"
    waypoints: np.ndarray = field(default_factory=lambda: np.empty((0, 0)))  # (W, n)

    @property
    def duration(self) -> float:
        return float(self.times[-1])


def _segment_trajectory(a: np.ndarray, b: np.ndarray, vmax: np.ndarray, amax: np.ndarray, gridpoints: int):
    """toppra's time-optimal rest-to-rest trajectory along the straight segment a -> b (or None)."""
    length = float(np.linalg.norm(b - a))
    tangent = (b - a) / length
    path = toppra.SimplePath(np.array([0.0, length]), np.vstack([a, b]), np.vstack([tangent, tangent]))
    return _parametrise(path, np.linspace(0.0, length, gridpoints), vmax, amax)


def _parametrise(path, grid: np.ndarray, vmax: np.ndarray, amax: np.ndarray):
    constraints = [toppra_constraint.JointVelocityConstraint(np.column_stack([-vmax, vmax])),
                   toppra_constraint.JointAccelerationConstraint(np.column_stack([-amax, amax]))]
    solver = toppra_algorithm.TOPPRA(constraints, path, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    try:
        return solver.compute_trajectory(0.0, 0.0)
    except (ToppraError, ValueError, ArithmeticError):  # a degenerate path: the caller falls back
        return None


class MotionPlanner:
    """Plans and times a move of the arm of ``kinematics`` in the scene of ``checker`` with ``settings``."""

    def __init__(self, kinematics: ArmKinematics, checker: CollisionChecker, settings: MotionSettings) -> None:
        self.kinematics = kinematics
        self.checker = checker
        self.settings = settings
        names = tuple(kinematics.config.arm_joints)
        self.joint_names = names
        n = len(names)
        urdf = np.asarray(kinematics.model.velocityLimit, np.float64)
        cap = settings.max_velocity_rad_s
        vmax = urdf * settings.velocity_scale
        missing = [names[i] for i in range(n) if not (np.isfinite(urdf[i]) and urdf[i] > 0)]
        if missing and cap <= 0:
            raise ValueError(f"the URDF gives no velocity limit for {', '.join(missing)}: set motion."
                             f"max_velocity_rad_s in {kinematics.config.source}")
        if cap > 0:
            vmax = np.where(np.isfinite(vmax) & (vmax > 0), np.minimum(vmax, cap), cap)
        self.velocity_limits = vmax
        self.acceleration_limits = np.asarray(settings.accelerations(n), np.float64)
        self.lower = np.asarray(kinematics.lower, np.float64)
        self.upper = np.asarray(kinematics.upper, np.float64)
        ou.setLogLevel(ou.LogLevel.LOG_WARN)  # OMPL's info lines (one per solve) are not ours to print

    # ------------------------------------------------------------------ checks
    def _config(self, q: np.ndarray, what: str) -> np.ndarray:
        q = np.asarray(q, np.float64)
        if q.shape != self.lower.shape or not np.all(np.isfinite(q)):
            raise ValueError(f"the {what} must be {self.lower.size} finite arm joint angles {self.joint_names}, "
                             f"got {np.asarray(q).tolist()}")
        tol = self.settings.limit_tolerance_rad
        outside = [f"{self.joint_names[i]} at {q[i]:.4f} rad outside [{self.lower[i]:.4f}, {self.upper[i]:.4f}]"
                   for i in range(q.size) if q[i] < self.lower[i] - tol or q[i] > self.upper[i] + tol]
        if outside:
            raise NoSafePath(f"the {what} is outside the joint limits: {'; '.join(outside)}")
        return np.clip(q, self.lower, self.upper)

    # ------------------------------------------------------------------ planning
    def plan(self, q_from: np.ndarray, q_to: np.ndarray) -> JointTrajectoryPlan:
        """The timed collision-free move from ``q_from`` to ``q_to`` (arm joints, rad); NoSafePath when the start
        or the goal touches something, is outside the joint limits, or no path is found within the budget."""
        a, b = self._config(q_from, "start"), self._config(q_to, "goal")
        for q, what in ((a, "start"), (b, "goal")):
            hit = self.checker.contacts(q)
            if hit:
                raise NoSafePath(f"the {what} configuration is in collision: {', '.join(hit)}")
        if float(np.max(np.abs(b - a))) < _REST:
            return self._at_rest(b)
        blocked = self.checker.path_contacts(a, b)
        if not blocked:
            return self._timed(np.vstack([a, b]), "straight")
        waypoints = self._rrt_connect(a, b, blocked)
        return self._timed(waypoints, "rrtconnect")

    def _at_rest(self, q: np.ndarray) -> JointTrajectoryPlan:
        z = np.zeros((1, q.size))
        return JointTrajectoryPlan(self.joint_names, np.zeros(1), q[None, :].copy(), z, z.copy(), "straight",
                                   q[None, :].copy())

    def _rrt_connect(self, a: np.ndarray, b: np.ndarray, blocked: list[str]) -> np.ndarray:
        s, n = self.settings, a.size
        level = ou.getLogLevel()
        ou.setLogLevel(ou.LogLevel.LOG_NONE)  # re-seeding after the first plan logs an error about exactly this
        ou.RNG.setSeed(s.seed + 1)  # OMPL refuses seed 0
        ou.setLogLevel(level)
        space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        for i in range(n):
            bounds.setLow(i, float(self.lower[i]))
            bounds.setHigh(i, float(self.upper[i]))
        space.setBounds(bounds)
        setup = og.SimpleSetup(space)
        checker = self.checker

        def valid(state) -> bool:
            return checker.free(np.fromiter((state[i] for i in range(n)), np.float64, n))

        setup.setStateValidityChecker(valid)
        info = setup.getSpaceInformation()
        # OMPL checks a motion every (resolution x the space's extent) of Euclidean joint distance: at least as
        # finely as check_step_rad on the joint moving most
        info.setStateValidityCheckingResolution(min(1.0, checker.scene.check_step_rad / space.getMaximumExtent()))
        start, goal = space.allocState(), space.allocState()
        for i in range(n):
            start[i], goal[i] = float(a[i]), float(b[i])
        setup.setStartAndGoalStates(start, goal)
        planner = og.RRTConnect(info)
        if s.planner_range_rad > 0:
            planner.setRange(s.planner_range_rad)
        setup.setPlanner(planner)
        status = setup.solve(s.planning_time_s)
        if status != ob.PlannerStatus.EXACT_SOLUTION:
            raise NoSafePath(f"no collision-free path found within the planning budget of {s.planning_time_s:g} s "
                             f"(motion.planning_time_s); the straight path touches {', '.join(blocked)}")
        path = setup.getSolutionPath()
        raw = self._states(path, a, b)
        if s.simplify_steps > 0:
            simplifier = setup.getPathSimplifier()
            empty = max(1, s.simplify_steps // 5)
            simplifier.reduceVertices(path, s.simplify_steps, empty, 0.33)
            simplifier.collapseCloseVertices(path, s.simplify_steps, empty)
            simplifier.reduceVertices(path, s.simplify_steps, empty, 1.0)
            short = self._states(path, a, b)
            if not self.checker.polyline_contacts(short):
                return short
        hit = self.checker.polyline_contacts(raw)
        if hit:
            raise NoSafePath(f"the planned path touches {', '.join(hit)} when re-checked every "
                             f"{checker.scene.check_step_rad:g} rad (planning_scene.check_step_rad)")
        return raw

    @staticmethod
    def _states(path, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        n = a.size
        pts = np.array([[st[i] for i in range(n)] for st in path.getStates()], np.float64)
        pts[0], pts[-1] = a, b
        keep = np.concatenate([[True], np.max(np.abs(np.diff(pts, axis=0)), axis=1) > _REST])
        pts = pts[keep]
        pts[-1] = b
        return pts

    # ------------------------------------------------------------------ timing
    def _timed(self, waypoints: np.ndarray, method: str) -> JointTrajectoryPlan:
        if self.settings.interpolation == "spline" and len(waypoints) > 2:
            plan = self._spline(waypoints, method)
            if plan is not None and not self.checker.polyline_contacts(plan.positions):
                return plan
        plan = self._linear(waypoints, method)
        hit = self.checker.polyline_contacts(plan.positions)
        if hit:
            raise NoSafePath(f"the timed trajectory touches {', '.join(hit)} between two of its points")
        return plan

    def _linear(self, waypoints: np.ndarray, method: str) -> JointTrajectoryPlan:
        """Each segment timed from rest to rest by toppra, sampled at ``samples`` instants over the whole move
        plus every waypoint's instant."""
        s, vmax, amax = self.settings, self.velocity_limits, self.acceleration_limits
        trajs, starts = [], [0.0]
        for a, b in zip(waypoints[:-1], waypoints[1:]):
            traj = _segment_trajectory(a, b, vmax, amax, s.gridpoints)
            if traj is None:
                return self._fallback(waypoints, method)
            trajs.append(traj)
            starts.append(starts[-1] + float(traj.duration))
        edges = np.array(starts)
        total = float(edges[-1])
        even = np.linspace(0.0, total, s.samples)
        even = even[np.min(np.abs(even[:, None] - edges[None, :]), axis=1) > 1e-6]
        times = np.sort(np.concatenate([even, edges]))
        # each instant to its segment; an instant on a waypoint belongs to the segment it starts (rest there)
        seg = np.clip(np.searchsorted(edges, times, side="right") - 1, 0, len(trajs) - 1)
        n = waypoints.shape[1]
        pos, vel, acc = (np.empty((times.size, n)) for _ in range(3))
        for k, traj in enumerate(trajs):
            idx = np.flatnonzero(seg == k)
            local = np.clip(times[idx] - edges[k], 0.0, float(traj.duration))
            pos[idx], vel[idx], acc[idx] = traj(local), traj(local, 1), traj(local, 2)
        rest = np.isin(times, edges)
        pos[rest] = waypoints[np.searchsorted(edges, times[rest])]
        vel[rest], acc[rest] = 0.0, 0.0  # the profile switches there: stopped, between a braking and a start
        return JointTrajectoryPlan(self.joint_names, times, pos, vel, acc, method, waypoints.copy())

    def _spline(self, waypoints: np.ndarray, method: str) -> JointTrajectoryPlan | None:
        """One smooth curve through the waypoints (clamped ends), timed by toppra as a whole."""
        s = self.settings
        knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1))])
        path = toppra.SplineInterpolator(knots, waypoints, bc_type="clamped")
        grid = np.linspace(0.0, float(knots[-1]), s.gridpoints * (len(waypoints) - 1))
        vmax, amax = self.velocity_limits, self.acceleration_limits
        traj = _parametrise(path, grid, SPLINE_LIMIT_SHARE * vmax, SPLINE_LIMIT_SHARE * amax)
        if traj is None:
            return None
        times = np.linspace(0.0, float(traj.duration), max(s.samples, 2 * len(waypoints)))
        pos, vel, acc = traj(times), traj(times, 1), traj(times, 2)
        if np.any(np.abs(vel) > vmax) or np.any(np.abs(acc) > amax):
            return None
        pos[0], pos[-1] = waypoints[0], waypoints[-1]
        vel[0], vel[-1], acc[0], acc[-1] = 0.0, 0.0, 0.0, 0.0
        return JointTrajectoryPlan(self.joint_names, times, pos, vel, acc, method, waypoints.copy())

    def _fallback(self, waypoints: np.ndarray, method: str) -> JointTrajectoryPlan:
        """toppra failed on a degenerate path (a tiny move): the waypoints alone, at rest, each segment long
        enough for a cubic between two rest points (peak speed 1.5 d/T, peak acceleration 6 d/T^2) to stay
        within the limits."""
        vmax, amax = self.velocity_limits, self.acceleration_limits
        times = [0.0]
        for a, b in zip(waypoints[:-1], waypoints[1:]):
            d = np.abs(b - a)
            times.append(times[-1] + float(np.max(np.maximum(1.5 * d / vmax, np.sqrt(6.0 * d / amax)))))
        z = np.zeros_like(waypoints)
        return JointTrajectoryPlan(self.joint_names, np.array(times), waypoints.copy(), z, z.copy(), method,
                                   waypoints.copy())
