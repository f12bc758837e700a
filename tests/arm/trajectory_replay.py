"""An independent check of commanded joint trajectories: every trajectory replayed in a pybullet client of its own
against the arm configuration's planning scene. Holds no tests itself.

Independent of what plans and executes the motion: it uses neither ``core.collision`` nor ``core.kinematics`` nor
avr_sim's scene. Its world: the configuration's URDF loaded by pybullet at the base pose (the locked joints at their
values), the table as a box whose top is the plane ``z = table_height``, the object body as the cylinder
(``object_radius``, ``object_height`` on the table at the origin, without margin), the configuration's obstacles and
the camera housing (``camera_box`` behind the optical frame, placed from pybullet's own forward kinematics of the tool
link and the camera mount). A trajectory is replayed as a joint trajectory controller executes it: from the state
before it (the previous trajectory's last point, or the arm's first state) through its points, cubic Hermite with
the points' velocities (straight lines without), sampled so that no joint moves more than ``step_rad`` between two
samples. At every sample ``p.getClosestPoints`` (distance 0: touching or penetrating) finds contacts of the links
and the camera with the table, the object body and the obstacles, and between links that are not adjacent (links
joined by a fixed joint form one rigid body; two rigid bodies joined by one movable joint are adjacent; the
configuration's ``disabled_pairs`` are skipped). The base's rigid body stands on the table and is not checked
against it.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

TABLE, OBJECT, CAMERA = "table", "object", "camera"


@dataclass(frozen=True)
class Commanded:
    """One commanded trajectory: joint names, times (N,), positions (N, n), velocities (N, n) or None."""

    joint_names: tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None

    @classmethod
    def from_msg(cls, msg) -> Commanded:
        times = np.array([pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9 for pt in msg.points])
        pos = np.array([list(pt.positions) for pt in msg.points], np.float64)
        vel = [list(pt.velocities) for pt in msg.points]
        n = len(msg.joint_names)
        has_v = all(len(v) == n for v in vel)
        return cls(tuple(msg.joint_names), times, pos, np.array(vel, np.float64) if has_v else None)


@dataclass
class Contact:
    trajectory: int
    time_s: float
    q: np.ndarray
    pairs: list[str] = field(default_factory=list)


class ReplayChecker:
    """The replay world of an arm configuration (``core.arm_config.ArmConfig``) in its own DIRECT client."""

    def __init__(self, config, step_rad: float = 0.01) -> None:
        self.config = config
        self.step_rad = float(step_rad)
        scene = config.planning_scene
        self.client = c = p.connect(p.DIRECT)
        quat = Rotation.from_euler("z", config.base_yaw_deg, degrees=True).as_quat().tolist()
        self.robot = p.loadURDF(str(config.urdf), list(config.base_xyz), quat, useFixedBase=True, physicsClientId=c)
        infos = [p.getJointInfo(self.robot, j, physicsClientId=c) for j in range(p.getNumJoints(self.robot,
                                                                                               physicsClientId=c))]
        self.joint = {i[1].decode(): int(i[0]) for i in infos}
        self.link_name = {-1: p.getBodyInfo(self.robot, physicsClientId=c)[0].decode(),
                          **{int(i[0]): i[12].decode() for i in infos}}
        self.link_index = {v: k for k, v in self.link_name.items()}
        for name, value in config.locked_joints.items():
            p.resetJointState(self.robot, self.joint[name], float(value), physicsClientId=c)
        self.arm = [self.joint[n] for n in config.arm_joints]
        # rigid bodies: links joined by fixed joints; adjacency: one movable joint between two rigid bodies
        group = {k: k for k in self.link_name}

        def root(k: int) -> int:
            while group[k] != k:
                k = group[k]
            return k
        movable_edges = []
        for i in infos:
            child, parent = int(i[0]), int(i[16])
            if i[2] == p.JOINT_FIXED:
                group[root(child)] = root(parent)
            else:
                movable_edges.append((child, parent))
        self.group = {k: root(k) for k in self.link_name}
        adjacent = {frozenset((self.group[a], self.group[b])) for a, b in movable_edges}
        self.colliding = [k for k in self.link_name
                          if p.getCollisionShapeData(self.robot, k, physicsClientId=c)]
        disabled = {frozenset(pair) for pair in scene.disabled_pairs}
        self.self_pairs = [] if not scene.self_collision else [
            (a, b) for a, b in itertools.combinations(self.colliding, 2)
            if self.group[a] != self.group[b] and frozenset((self.group[a], self.group[b])) not in adjacent
            and frozenset((self.link_name[a], self.link_name[b])) not in disabled]
        self.base_group = self.group[-1]
        # the scene
        top = scene.table_height
        self.bodies: dict[str, int] = {
            TABLE: self._box((3.0, 3.0, 0.1), (0.0, 0.0, top - 0.05)),
            OBJECT: self._cylinder(scene.object_radius, scene.object_height, (0.0, 0.0, top + scene.object_height / 2)),
        }
        for ob in scene.obstacles:
            orn = Rotation.from_euler("xyz", ob.rpy_deg, degrees=True).as_quat().tolist()
            if ob.shape == "box":
                self.bodies[ob.name] = self._box(ob.size, ob.xyz, orn)
            elif ob.shape == "sphere":
                shape = p.createCollisionShape(p.GEOM_SPHERE, radius=ob.size[0], physicsClientId=c)
                self.bodies[ob.name] = p.createMultiBody(0.0, shape, -1, list(ob.xyz), orn, physicsClientId=c)
            else:
                self.bodies[ob.name] = self._cylinder(ob.size[0], ob.size[1], ob.xyz, orn)
        self.pairs_skipped = sorted(" - ".join(sorted(pair)) for pair in disabled)
        self.camera = None
        self.tool = self.link_index[config.tool_link]
        if scene.camera_housing:
            self.camera = self._box(scene.camera_box, (0.0, 0.0, -5.0))
            mount_rot = Rotation.from_euler("xyz", config.camera_rpy_deg, degrees=True)
            behind = mount_rot.apply([0.0, 0.0, -scene.camera_box[2] / 2])
            self._camera_in_tool = (np.asarray(config.camera_xyz) + behind, mount_rot)
        # the housing is mounted on the tool: never checked against the tool's rigid body
        self.camera_excluded = {k for k in self.colliding if self.group[k] == self.group[self.tool]}

    def _box(self, size, xyz, orn=(0.0, 0.0, 0.0, 1.0)) -> int:
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[s / 2 for s in size], physicsClientId=self.client)
        return p.createMultiBody(0.0, shape, -1, list(xyz), list(orn), physicsClientId=self.client)

    def _cylinder(self, radius, length, xyz, orn=(0.0, 0.0, 0.0, 1.0)) -> int:
        shape = p.createCollisionShape(p.GEOM_CYLINDER, radius=radius, height=length, physicsClientId=self.client)
        return p.createMultiBody(0.0, shape, -1, list(xyz), list(orn), physicsClientId=self.client)

    def close(self) -> None:
        if self.client >= 0:
            p.disconnect(self.client)
            self.client = -1

    # ------------------------------------------------------------------ one configuration
    def set_arm(self, q: np.ndarray) -> None:
        for j, v in zip(self.arm, q):
            p.resetJointState(self.robot, j, float(v), physicsClientId=self.client)
        if self.camera is not None:
            ls = p.getLinkState(self.robot, self.tool, computeForwardKinematics=True, physicsClientId=self.client)
            tool = Rotation.from_quat(ls[5])
            offset, mount = self._camera_in_tool
            pos = np.asarray(ls[4]) + tool.apply(offset)
            p.resetBasePositionAndOrientation(self.camera, pos.tolist(), (tool * mount).as_quat().tolist(),
                                              physicsClientId=self.client)

    def camera_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The optical frame from pybullet's forward kinematics (position, rotation matrix)."""
        ls = p.getLinkState(self.robot, self.tool, computeForwardKinematics=True, physicsClientId=self.client)
        tool = Rotation.from_quat(ls[5])
        mount = Rotation.from_euler("xyz", self.config.camera_rpy_deg, degrees=True)
        return np.asarray(ls[4]) + tool.apply(self.config.camera_xyz), (tool * mount).as_matrix()

    def contacts(self, q: np.ndarray) -> list[str]:
        """Every touching or penetrating pair at arm joints ``q``: 'link - table', 'link_a - link_b', ..."""
        self.set_arm(q)
        c, out = self.client, []
        for name, body in self.bodies.items():
            for pt in p.getClosestPoints(self.robot, body, 0.0, physicsClientId=c):
                link = pt[3]
                if name == TABLE and self.group[link] == self.base_group:
                    continue
                out.append(f"{self.link_name[link]} - {name}")
            if self.camera is not None and p.getClosestPoints(self.camera, body, 0.0, physicsClientId=c):
                out.append(f"{CAMERA} - {name}")
        if self.camera is not None:
            for pt in p.getClosestPoints(self.robot, self.camera, 0.0, physicsClientId=c):
                if pt[3] not in self.camera_excluded:
                    out.append(f"{self.link_name[pt[3]]} - {CAMERA}")
        for a, b in self.self_pairs:
            if p.getClosestPoints(self.robot, self.robot, 0.0, a, b, physicsClientId=c):
                out.append(f"{self.link_name[a]} - {self.link_name[b]}")
        return sorted(set(out))

    # ------------------------------------------------------------------ a trajectory
    def samples(self, start: np.ndarray, traj: Commanded) -> tuple[np.ndarray, np.ndarray]:
        """(times, arm joint positions) along ``traj`` from the arm state ``start``, no joint moving more than
        ``step_rad`` between two samples."""
        cols = {n: i for i, n in enumerate(traj.joint_names)}
        n_arm = len(self.config.arm_joints)
        pos = np.tile(np.asarray(start, np.float64), (traj.times.size, 1))
        vel = None if traj.velocities is None else np.zeros_like(pos)
        for k, name in enumerate(self.config.arm_joints):
            if name in cols:
                pos[:, k] = traj.positions[:, cols[name]]
                if vel is not None:
                    vel[:, k] = traj.velocities[:, cols[name]]
        times = traj.times.astype(np.float64)
        if times[0] > 0.0:
            times = np.concatenate([[0.0], times])
            pos = np.vstack([np.asarray(start, np.float64).reshape(1, n_arm), pos])
            if vel is not None:
                vel = np.vstack([np.zeros((1, n_arm)), vel])
        out_t, out_q = [times[:1]], [pos[:1]]
        for i in range(times.size - 1):
            h = times[i + 1] - times[i]
            n = max(1, math.ceil(float(np.max(np.abs(pos[i + 1] - pos[i]))) / self.step_rad))
            while True:
                s = np.linspace(0.0, 1.0, n + 1)[1:, None]
                if vel is None:
                    q = pos[i] + s * (pos[i + 1] - pos[i])
                else:
                    q = ((2 * s**3 - 3 * s**2 + 1) * pos[i] + (s**3 - 2 * s**2 + s) * h * vel[i]
                         + (-2 * s**3 + 3 * s**2) * pos[i + 1] + (s**3 - s**2) * h * vel[i + 1])
                steps = np.abs(np.diff(np.vstack([pos[i:i + 1], q]), axis=0))
                if float(steps.max(initial=0.0)) <= self.step_rad + 1e-12:
                    break
                n *= 2
            out_t.append(times[i] + s[:, 0] * h)
            out_q.append(q)
        return np.concatenate(out_t), np.vstack(out_q)

    def check(self, start: np.ndarray, trajectories: list[Commanded]) -> tuple[list[Contact], int]:
        """Replay ``trajectories`` one after another from the arm state ``start``; (contacts, samples checked)."""
        found, checked = [], 0
        q0 = np.asarray(start, np.float64)
        for k, traj in enumerate(trajectories):
            times, qs = self.samples(q0, traj)
            for t, q in zip(times, qs):
                pairs = self.contacts(q)
                checked += 1
                if pairs:
                    found.append(Contact(k, float(t), q.copy(), pairs))
            q0 = qs[-1]
        return found, checked
