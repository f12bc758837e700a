"""Inverse kinematics that respects joint limits: damped least squares on pybullet's Jacobian. ROS-free.

pybullet's ``calculateInverseKinematics`` ignores the Panda's joint limits on many poses, so this module
iterates ``dq = J^T (J J^T + lambda^2 I)^-1 e`` on ``calculateJacobian`` (6-D error: position and
rotation vector of the tool frame), clamps every step to the joint limits, starts from the previous
solution (warm start) and, when that fails, from a fixed, seeded list of other starts. A solution is
accepted only when the tool frame is within ``position_tol`` and ``angle_tol`` of the target (checked by
forward kinematics) and, when a ``validate`` callback is given, when it accepts the configuration
(e.g. no contact with the table). Otherwise ``IKError`` names the target.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation


class IKError(RuntimeError):
    """The target tool pose cannot be reached within the tolerances and the joint limits."""

    def __init__(self, message: str, target_position: np.ndarray, target_rotation: np.ndarray) -> None:
        super().__init__(message)
        self.target_position = np.asarray(target_position)
        self.target_rotation = np.asarray(target_rotation)


@dataclass
class IKResult:
    q: np.ndarray  # (n,) joint positions of the controlled joints, rad
    position_error: float  # m
    angle_error_deg: float  # full rotation error, degrees
    axis_error_deg: float  # angle between the reached and the target tool z axes (the optical axis), degrees
    iterations: int
    starts: int


class DLSIK:
    """Damped-least-squares IK for the tool frame ``(tool_position, tool_rotation)`` of ``link`` of ``body``."""

    def __init__(self, client: int, body: int, link: int, joints: Sequence[int], tool_position: Sequence[float],
                 tool_rotation: np.ndarray | None = None, damping: float = 0.05, max_iterations: int = 120,
                 position_tol: float = 0.01, angle_tol_deg: float = 1.0, converge_position: float = 5e-4,
                 converge_angle_deg: float = 0.1, restarts: int = 24, seed: int = 0,
                 validate: Callable[[np.ndarray], bool] | None = None) -> None:
        self.client, self.body, self.link = client, body, link
        self.joints = [int(j) for j in joints]
        info = [p.getJointInfo(body, j, physicsClientId=client) for j in self.joints]
        self.lower = np.array([i[8] for i in info], np.float64) + 1e-4
        self.upper = np.array([i[9] for i in info], np.float64) - 1e-4
        # every movable joint in pybullet's order: calculateJacobian wants all of them
        self.movable = [j for j in range(p.getNumJoints(body, physicsClientId=client))
                        if p.getJointInfo(body, j, physicsClientId=client)[2] != p.JOINT_FIXED]
        self._cols = [self.movable.index(j) for j in self.joints]
        self.tool_position = np.asarray(tool_position, np.float64)
        self.tool_rotation = np.eye(3) if tool_rotation is None else np.asarray(tool_rotation, np.float64)
        ls = p.getLinkState(body, link, physicsClientId=client)
        r_inertial = np.asarray(p.getMatrixFromQuaternion(ls[3])).reshape(3, 3)
        # calculateJacobian takes the point in the link's centre-of-mass frame
        self._tool_in_com = r_inertial.T @ (self.tool_position - np.asarray(ls[2]))
        self.damping = float(damping)
        self.max_iterations = int(max_iterations)
        self.position_tol, self.angle_tol_deg = float(position_tol), float(angle_tol_deg)
        self.converge_position, self.converge_angle = float(converge_position), np.radians(converge_angle_deg)
        self.validate = validate
        rng = np.random.default_rng(seed)
        mid = (self.lower + self.upper) / 2
        self._starts = [mid] + [rng.uniform(self.lower, self.upper) for _ in range(restarts)]

    # ------------------------------------------------------------------ kinematics
    def set_joints(self, q: np.ndarray) -> None:
        for j, v in zip(self.joints, q):
            p.resetJointState(self.body, j, float(v), physicsClientId=self.client)

    def joint_positions(self) -> np.ndarray:
        return np.array([s[0] for s in p.getJointStates(self.body, self.joints, physicsClientId=self.client)])

    def tool_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) and rotation (3, 3) of the tool frame at the current joint positions."""
        ls = p.getLinkState(self.body, self.link, computeForwardKinematics=True, physicsClientId=self.client)
        r = np.asarray(p.getMatrixFromQuaternion(ls[5])).reshape(3, 3)
        return np.asarray(ls[4]) + r @ self.tool_position, r @ self.tool_rotation

    def _errors(self, pos: np.ndarray, rot: np.ndarray, tp: np.ndarray, tr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        e_p = tp - pos
        e_o = Rotation.from_matrix(tr @ rot.T).as_rotvec()
        return e_p, e_o

    def _descend(self, q: np.ndarray, tp: np.ndarray, tr: np.ndarray) -> tuple[np.ndarray, int]:
        all_q = np.array([s[0] for s in p.getJointStates(self.body, self.movable, physicsClientId=self.client)])
        lam2 = self.damping ** 2
        it = 0
        while it < self.max_iterations:
            it += 1
            self.set_joints(q)
            pos, rot = self.tool_pose()
            e_p, e_o = self._errors(pos, rot, tp, tr)
            if np.linalg.norm(e_p) < self.converge_position and np.linalg.norm(e_o) < self.converge_angle:
                break
            all_q[self._cols] = q
            zeros = [0.0] * len(self.movable)
            j_lin, j_ang = p.calculateJacobian(self.body, self.link, self._tool_in_com.tolist(), all_q.tolist(), zeros,
                                               zeros, physicsClientId=self.client)
            jac = np.vstack([np.asarray(j_lin)[:, self._cols], np.asarray(j_ang)[:, self._cols]])
            err = np.concatenate([e_p, e_o])
            step = jac.T @ np.linalg.solve(jac @ jac.T + lam2 * np.eye(6), err)
            norm = np.linalg.norm(step)
            if norm > 0.3:
                step *= 0.3 / norm
            q = np.clip(q + step, self.lower, self.upper)
        return q, it

    def solve(self, target_position: Sequence[float], target_rotation: np.ndarray,
              q_start: np.ndarray | None = None) -> IKResult:
        """Joint positions that put the tool frame at the target; the robot is left there. Raise IKError."""
        tp = np.asarray(target_position, np.float64)
        tr = np.asarray(target_rotation, np.float64)
        if tp.shape != (3,) or tr.shape != (3, 3) or not (np.all(np.isfinite(tp)) and np.all(np.isfinite(tr))):
            raise ValueError(f"IK target must be a finite position (3,) and rotation (3, 3), got {tp.shape}, {tr.shape}")
        starts = ([np.clip(np.asarray(q_start, np.float64), self.lower, self.upper)] if q_start is not None else [])
        starts += self._starts
        total = 0
        best: tuple[float, np.ndarray] | None = None
        for n, q0 in enumerate(starts, 1):
            q, it = self._descend(q0.copy(), tp, tr)
            total += it
            self.set_joints(q)
            pos, rot = self.tool_pose()
            e_p, e_o = self._errors(pos, rot, tp, tr)
            pe, ae = float(np.linalg.norm(e_p)), float(np.degrees(np.linalg.norm(e_o)))
            axis = float(np.degrees(np.arccos(np.clip(rot[:, 2] @ tr[:, 2], -1.0, 1.0))))
            ok = pe <= self.position_tol and ae <= self.angle_tol_deg
            if ok and (self.validate is None or self.validate(q)):
                return IKResult(q, pe, ae, axis, total, n)
            score = pe + ae / 100.0
            if best is None or score < best[0]:
                best = (score, q)
        if q_start is not None:
            self.set_joints(np.clip(np.asarray(q_start, np.float64), self.lower, self.upper))
        raise IKError(f"IK cannot reach the tool pose at position {np.round(tp, 4).tolist()} m with optical axis "
                      f"{np.round(tr[:, 2], 3).tolist()} within {self.position_tol * 100:g} cm / {self.angle_tol_deg:g} "
                      f"deg inside the joint limits (tried {len(starts)} starts)", tp, tr)
