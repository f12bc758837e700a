"""Collision checks of the arm against the planning scene and itself, on the URDF's collision geometry
(pinocchio + coal). ROS-free.

The URDF's collision meshes are loaded on the same reduction as ``core.kinematics`` (the locked joints held at
their values), so a configuration is the arm joints in the configuration's order. The scene bodies
(``core.planning_scene``) are placed in the arm base frame: the table as a wide slab whose top is
``table_margin`` above ``z = table_height``, the object cylinder, the obstacles, and the camera housing as a box
behind the optical frame on the tool. Pairs never checked: bodies on the same joint of the reduced model (they
do not move relative to each other: the hand, its held fingers and the camera housing), links joined by one URDF
joint (links without collision geometry in between skipped), the table against the base link and the link of the
first arm joint (they stand on it), and the configured ``disabled_pairs``. A contact is named by its two bodies,
"panda_link5 - table" (link names, "table", "object", "camera" or the obstacle's name).
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import coal
import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from .planning_scene import CAMERA, OBJECT, TABLE, Obstacle, PlanningSceneConfig

if TYPE_CHECKING:
    from .kinematics import ArmKinematics

#: the table as a slab (m): far wider than any arm's reach and deeper than it can dip (a box, not a halfspace:
#: coal's mesh-halfspace test costs ~0.2 ms a link, the box's bounding-volume test rejects at once)
TABLE_SLAB = (20.0, 20.0, 2.0)


def _shape(obstacle: Obstacle) -> coal.CollisionGeometry:
    if obstacle.shape == "box":
        return coal.Box(*obstacle.size)
    if obstacle.shape == "sphere":
        return coal.Sphere(obstacle.size[0])
    return coal.Cylinder(obstacle.size[0], obstacle.size[1])


def _link_parents(full: pin.Model, links: set[str]) -> dict[str, str]:
    """For every link with collision geometry, the nearest link above it in the URDF tree that has some."""
    frames = full.frames
    parents = {}
    for link in links:
        f = full.getFrameId(link, pin.FrameType.BODY)
        p = frames[f].parentFrame
        while p != 0:
            if frames[p].type == pin.FrameType.BODY and frames[p].name in links:
                parents[link] = frames[p].name
                break
            p = frames[p].parentFrame
    return parents


class CollisionChecker:
    """Contacts of the arm of ``kinematics`` in ``scene`` at a configuration or along a straight joint path.
    Not thread-safe: one checker per thread."""

    def __init__(self, kinematics: ArmKinematics, scene: PlanningSceneConfig) -> None:
        cfg = kinematics.config
        self.scene = scene
        self.joint_names = tuple(cfg.arm_joints)
        full = kinematics.full_model
        geom = pin.buildGeomFromUrdf(full, str(cfg.urdf), pin.GeometryType.COLLISION,
                                     package_dirs=[str(cfg.urdf.parent)])
        if kinematics.locked_joint_ids:
            model, geom = pin.buildReducedModel(full, geom, kinematics.locked_joint_ids, kinematics.reference_q)
        else:
            model = full
        if list(model.names) != list(kinematics.model.names):
            raise ValueError(f"the collision model's joints {list(model.names)} differ from the kinematics' "
                             f"{list(kinematics.model.names)}; fix {cfg.source}")
        self.model = model
        n_arm = len(geom.geometryObjects)
        # body name of every geometry object: its link (several objects of one link share the name)
        names = [model.frames[g.parentFrame].name for g in geom.geometryObjects]
        links = set(names)
        parents = _link_parents(full, links)

        # scene bodies, placed in the arm base frame
        to_base = pin.SE3(kinematics.base_rotation.T, -kinematics.base_rotation.T @ kinematics.base_position)

        def world(xyz: tuple[float, float, float] | np.ndarray, rpy_deg=(0.0, 0.0, 0.0)) -> pin.SE3:
            rot = Rotation.from_euler("xyz", rpy_deg, degrees=True).as_matrix()
            return to_base * pin.SE3(rot, np.asarray(xyz, np.float64))

        def add(name: str, joint: int, frame: int, placement: pin.SE3, shape: coal.CollisionGeometry) -> int:
            names.append(name)
            return geom.addGeometryObject(pin.GeometryObject(name, joint, frame, placement, shape))

        s = scene
        clash = sorted({o.name for o in s.obstacles} & links)
        if clash:
            raise ValueError(f"{s.source or cfg.source}: planning_scene.obstacles: {', '.join(clash)} is a link of "
                             f"{cfg.urdf.name}; give the obstacle another name")
        table = add(TABLE, 0, 0, world((0.0, 0.0, s.table_height + s.table_margin - TABLE_SLAB[2] / 2)),
                    coal.Box(*TABLE_SLAB))
        height = s.object_height + s.object_margin
        add(OBJECT, 0, 0, world((0.0, 0.0, s.table_height + height / 2)),
            coal.Cylinder(s.object_radius + s.object_margin, height))
        for obs in s.obstacles:
            add(obs.name, 0, 0, world(obs.xyz, obs.rpy_deg), _shape(obs))
        cam_frame = kinematics.model.frames[kinematics.camera_frame]
        camera = -1
        if s.camera_housing:
            behind = pin.SE3(np.eye(3), np.array([0.0, 0.0, -s.camera_box[2] / 2]))
            camera = add(CAMERA, cam_frame.parentJoint, 0, cam_frame.placement * behind, coal.Box(*s.camera_box))
        known = set(names)
        bad = sorted({n for pair in s.disabled_pairs for n in pair if n not in known})
        if bad:
            raise ValueError(f"{s.source or cfg.source}: planning_scene.disabled_pairs names {', '.join(bad)}, not "
                             f"a body of the scene (known: {', '.join(sorted(known))})")
        disabled = {frozenset(p) for p in s.disabled_pairs}

        joints = [g.parentJoint for g in geom.geometryObjects]
        first_joint = 1  # the base link (joint 0) and the first arm link stand on the table
        candidates: list[tuple[int, int]] = []
        if s.self_collision:
            candidates += [(i, j) for i in range(n_arm) for j in range(i + 1, n_arm)]
        scene_ids = [i for i in range(n_arm, len(names)) if i != camera]
        candidates += [(i, j) for i in range(n_arm) for j in scene_ids]
        if camera >= 0:
            candidates += [(i, camera) for i in range(n_arm)] + [(camera, j) for j in scene_ids]
        excluded: dict[tuple[str, str], str] = {}
        pairs = []
        for i, j in candidates:
            a, b = names[i], names[j]
            on_arm = j < n_arm or j == camera  # i is on the arm then too
            if on_arm and joints[i] == joints[j]:
                reason = "rigid"  # one body of the reduced model
            elif j < n_arm and (parents.get(a) == b or parents.get(b) == a):
                reason = "adjacent"
            elif j == table and joints[i] <= first_joint:
                reason = "stands on it"
            elif frozenset((a, b)) in disabled:
                reason = "disabled"
            else:
                pairs.append((i, j))
                continue
            excluded[(a, b)] = reason
        for i, j in pairs:
            geom.addCollisionPair(pin.CollisionPair(i, j))
        self.geometry = geom
        self._pair_names = [(names[i], names[j]) for i, j in pairs]
        self.excluded_pairs: dict[tuple[str, str], str] = excluded
        self.bodies: tuple[str, ...] = tuple(dict.fromkeys(names))
        self.links: tuple[str, ...] = tuple(dict.fromkeys(names[:n_arm]))  # the arm's bodies: its links
        self._data = model.createData()
        self._gdata = pin.GeometryData(geom)
        self._n = model.nq

    @property
    def pairs(self) -> tuple[tuple[str, str], ...]:
        """The body pairs checked (one entry per pair of geometry objects)."""
        return tuple(self._pair_names)

    def _q(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, np.float64)
        if q.shape != (self._n,) or not np.all(np.isfinite(q)):
            raise ValueError(f"a configuration is {self._n} finite arm joint angles {self.joint_names}, "
                             f"got shape {q.shape}")
        return q

    def free(self, q: np.ndarray) -> bool:
        """True when no checked pair touches at arm joints ``q`` (rad)."""
        return self._free(self._q(q))

    def _free(self, q: np.ndarray) -> bool:
        return not pin.computeCollisions(self.model, self._data, self.geometry, self._gdata, q, True)

    def contacts(self, q: np.ndarray) -> list[str]:
        """The touching pairs at arm joints ``q`` as "body - body", sorted; [] when free."""
        if not pin.computeCollisions(self.model, self._data, self.geometry, self._gdata, self._q(q), False):
            return []
        hits = {f"{a} - {b}" for (a, b), res in zip(self._pair_names, self._gdata.collisionResults)
                if res.isCollision()}
        return sorted(hits)

    def path_contacts(self, q_from: np.ndarray, q_to: np.ndarray) -> list[str]:
        """The contacts of the first touching configuration on the straight joint path from ``q_from`` to
        ``q_to`` (both ends included, checked every ``check_step_rad`` of the joint moving most); [] when free."""
        return self.polyline_contacts(np.vstack([self._q(q_from), self._q(q_to)]))

    def polyline_contacts(self, points: np.ndarray) -> list[str]:
        """``path_contacts`` along the straight segments between consecutive rows of ``points`` (N, n), from
        the first; each configuration checked once."""
        pts = np.asarray(points, np.float64)
        if pts.ndim != 2 or pts.shape[1] != self._n or not np.all(np.isfinite(pts)):
            raise ValueError(f"a path is (N, {self._n}) finite arm joint angles {self.joint_names}, got shape "
                             f"{pts.shape}")
        if not self._free(pts[0]):
            return self.contacts(pts[0])
        step = self.scene.check_step_rad
        for a, b in zip(pts[:-1], pts[1:]):
            n = max(1, math.ceil(float(np.max(np.abs(b - a), initial=0.0)) / step - 1e-9))
            for t in np.arange(1, n + 1) / n:
                q = a + t * (b - a)
                if not self._free(q):
                    return self.contacts(q)
        return []
