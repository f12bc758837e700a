"""The scene of any arm configuration: the table and the object (``stage``), the arm of the configuration's URDF at
its base pose, the camera housing on its tool, and a turntable when the configuration has one. ROS-free.

Workcell frame = the stage's world frame: origin on the object's vertical axis at the table top, z up. The arm
(``core.arm_config.ArmConfig``: the URDF from a file or ``pybullet_data://...``) stands with its base link at
``base.xyz`` turned by ``base.yaw_deg``; its joints are found by name, the locked joints held at their values. The
camera optical frame is where the arm configuration's kinematics puts it (``core.kinematics.ArmKinematics
.camera_pose``, the driver's forward kinematics): a rendered frame is taken exactly where the driver thinks the
camera is. The object stands at the origin; with a turntable its yaw is the turntable angle, without one the
table's, and a placement may turn it by a further yaw (``place``).

``arm_meshes``: ``coarse`` (default) draws each link with its collision geometry (a few thousand triangles: the
tiny renderer's cost grows with the triangles of every body, in view or not), ``full`` with the URDF's visual
meshes. The arm is never in the camera's view (docs/simulation.md), so both give the same image.
"""
from __future__ import annotations

import copy
import hashlib
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from avr_nodes.core.arm_config import ArmConfig
from avr_nodes.core.kinematics import ArmKinematics

from . import assets
from .objects import ObjectSet
from .stage import Stage

ARM_MESHES = ("coarse", "full")
#: the camera housing (x, y, z extents in the optical frame, m) when the configuration's planning scene names none
CAMERA_BOX = (0.06, 0.06, 0.044)
HOUSING_RGBA = (0.12, 0.12, 0.14, 1.0)
LENS_RGBA = (0.05, 0.05, 0.3, 1.0)


def _mesh_path(filename: str, folder: Path) -> str:
    """An absolute path for a URDF mesh reference (relative, ``file://`` or ``package://``), as pybullet finds it
    from the URDF's folder; the reference unchanged when no such file exists."""
    text = filename[len("file://"):] if filename.startswith("file://") else filename
    if text.startswith("package://"):
        rest = Path(text[len("package://"):])
        tails = [rest, Path(*rest.parts[1:])] if len(rest.parts) > 1 else [rest]
        for base in (folder, *folder.parents):
            for tail in tails:
                if (base / tail).is_file():
                    return str(base / tail)
        return filename
    path = Path(text) if Path(text).is_absolute() else folder / text
    return str(path) if path.is_file() else filename


def coarse_urdf(urdf: Path, cache_dir: str | os.PathLike[str] | None) -> Path:
    """A copy of ``urdf`` whose links are drawn with their collision geometry (links without one keep their visual),
    every mesh reference absolute; written once into the asset cache, named by its content."""
    tree = ET.parse(urdf)
    folder = urdf.resolve().parent
    for mesh in tree.getroot().iter("mesh"):
        if mesh.get("filename"):
            mesh.set("filename", _mesh_path(str(mesh.get("filename")), folder))
    for link in tree.getroot().iter("link"):
        collisions, visuals = link.findall("collision"), link.findall("visual")
        if not collisions:
            continue
        material = next((v.find("material") for v in visuals if v.find("material") is not None), None)
        for v in visuals:
            link.remove(v)
        for c in collisions:
            visual = ET.SubElement(link, "visual")
            for child in c:
                visual.append(copy.deepcopy(child))
            if material is not None:
                visual.append(copy.deepcopy(material))
    text = ET.tostring(tree.getroot(), encoding="unicode").encode("ascii", "xmlcharrefreplace").decode("ascii")
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    return assets.write_text(assets.asset_dir(cache_dir) / f"{urdf.stem}_coarse_{digest}.urdf", text)


def arm_urdf(urdf: Path, arm_meshes: str, cache_dir: str | os.PathLike[str] | None) -> Path:
    """The URDF to load for ``arm_meshes`` ('coarse' or 'full')."""
    if arm_meshes not in ARM_MESHES:
        raise ValueError(f"arm_meshes must be one of {ARM_MESHES}, got {arm_meshes!r}")
    return urdf if arm_meshes == "full" else coarse_urdf(urdf, cache_dir)


def camera_box(config: ArmConfig) -> tuple[float, float, float]:
    """The camera housing's extents: the planning scene's ``camera_box`` when the configuration has one."""
    scene = getattr(config, "planning_scene", None)
    box = getattr(scene, "camera_box", None)
    return CAMERA_BOX if box is None else (float(box[0]), float(box[1]), float(box[2]))


class ArmScene:
    """Stage + the arm of ``config`` in one pybullet client (see the module docstring)."""

    def __init__(self, client: int, object_set: ObjectSet, config: ArmConfig, background: str = "uniform",
                 background_seed: int = 0, cache_dir: str | os.PathLike[str] | None = None,
                 arm_meshes: str = "coarse", kinematics: ArmKinematics | None = None) -> None:
        self.client = client
        self.config = config
        self.kinematics = kinematics if kinematics is not None else ArmKinematics(config)
        self.stage = Stage(client, object_set, background, background_seed, cache_dir, table_legs=True)
        quat = Rotation.from_euler("z", config.base_yaw_deg, degrees=True).as_quat().tolist()
        self.robot = p.loadURDF(str(arm_urdf(Path(config.urdf), arm_meshes, cache_dir)), list(config.base_xyz), quat,
                                useFixedBase=True, physicsClientId=client)
        infos = [p.getJointInfo(self.robot, j, physicsClientId=client)
                 for j in range(p.getNumJoints(self.robot, physicsClientId=client))]
        self.joint_index: dict[str, int] = {i[1].decode(): int(i[0]) for i in infos}
        #: link index -> link name (-1: the base link)
        self.link_names: dict[int, str] = {-1: p.getBodyInfo(self.robot, physicsClientId=client)[0].decode(),
                                           **{int(i[0]): i[12].decode() for i in infos}}
        missing = [n for n in (*config.arm_joints, *config.locked_joints) if n not in self.joint_index]
        if missing:
            raise ValueError(f"joints {missing} are not in {config.urdf} as pybullet loads it (it has "
                             f"{sorted(self.joint_index)}); fix {config.source}")
        for name, value in config.locked_joints.items():
            p.resetJointState(self.robot, self.joint_index[name], float(value), physicsClientId=client)
        self.arm_indices = [self.joint_index[n] for n in config.arm_joints]
        self.turntable: str | None = getattr(config, "turntable_joint", None) or None
        self.camera_body = self._housing(camera_box(config))
        for name in object_set.class_names:  # every object loaded now, the first one in place
            self.stage.set_object(name)
        self.stage.set_object(object_set.class_names[0])
        self.object_yaw_deg = 0.0  # the placement's yaw (on the turntable: relative to it)
        self.turntable_rad = 0.0
        self.q = np.asarray(self.kinematics.home_q, np.float64).copy()
        self.set_arm(self.q)

    def _housing(self, box: tuple[float, float, float]) -> int:
        """A visual-only camera housing behind the optical centre (its lens at the centre, facing +z)."""
        c = self.client
        half = [b / 2.0 for b in box]
        housing = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=list(HOUSING_RGBA),
                                      visualFramePosition=[0, 0, -half[2] - 0.006], physicsClientId=c)
        lens = p.createVisualShape(p.GEOM_CYLINDER, radius=min(half[0], half[1]) * 0.45, length=0.006,
                                   rgbaColor=list(LENS_RGBA), visualFramePosition=[0, 0, -0.003], physicsClientId=c)
        return p.createMultiBody(
            0.0, -1, housing, linkMasses=[0.0], linkCollisionShapeIndices=[-1], linkVisualShapeIndices=[lens],
            linkPositions=[[0, 0, 0]], linkOrientations=[[0, 0, 0, 1]], linkInertialFramePositions=[[0, 0, 0]],
            linkInertialFrameOrientations=[[0, 0, 0, 1]], linkParentIndices=[0], linkJointTypes=[p.JOINT_FIXED],
            linkJointAxis=[[0, 0, 1]], physicsClientId=c)

    # ------------------------------------------------------------------ state
    @property
    def joint_names(self) -> list[str]:
        """What the arm reports: its joints, the locked ones, then the turntable (if any)."""
        return [*self.config.arm_joints, *self.config.locked_joints, *([self.turntable] if self.turntable else [])]

    @property
    def movable(self) -> list[str]:
        """What a trajectory may command: the arm joints, then the turntable (if any)."""
        return [*self.config.arm_joints, *([self.turntable] if self.turntable else [])]

    def joint_positions(self) -> np.ndarray:
        """The positions of ``joint_names`` (rad, m)."""
        locked = [float(v) for v in self.config.locked_joints.values()]
        return np.array([*self.q, *locked, *([self.turntable_rad] if self.turntable else [])], np.float64)

    def set_arm(self, q: np.ndarray) -> None:
        """Put the arm joints at ``q`` (rad, the configuration's order) and the housing on the camera frame."""
        self.q = np.asarray(q, np.float64).reshape(len(self.arm_indices)).copy()
        for j, v in zip(self.arm_indices, self.q):
            p.resetJointState(self.robot, j, float(v), physicsClientId=self.client)
        pos, rot = self.camera_pose()
        p.resetBasePositionAndOrientation(self.camera_body, pos.tolist(), Rotation.from_matrix(rot).as_quat().tolist(),
                                          physicsClientId=self.client)

    def set_turntable(self, angle_rad: float) -> None:
        """Turn the turntable (and the object on it); without a turntable a ValueError."""
        if not self.turntable:
            raise ValueError(f"the arm configuration {self.config.source} has no turntable")
        self.turntable_rad = float(angle_rad)
        self._object_yaw()

    def place(self, class_name: str, yaw_deg: float | None = None) -> float:
        """Put ``class_name`` in the cell, turned by ``yaw_deg`` (None: 0) about z (on a turntable: relative to
        it); returns the object's yaw in the workcell, degrees."""
        self.stage.set_object(class_name)
        self.object_yaw_deg = 0.0 if yaw_deg is None else float(yaw_deg)
        return self._object_yaw()

    def _object_yaw(self) -> float:
        self.stage.set_yaw(float(np.degrees(self.turntable_rad)) + self.object_yaw_deg)
        return self.stage.yaw_deg

    def camera_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Workcell position (3,) and rotation (3, 3) of the camera optical frame (x right, y down, z forward)."""
        return self.kinematics.camera_pose(self.q)

    def render(self, width: int, height: int, fov_deg: float,
               segmentation: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """The camera image (RGB) from the camera frame (and the segmentation mask when asked)."""
        pos, rot = self.camera_pose()
        dist = float(np.linalg.norm(self.stage.centre - pos))
        return self.stage.render_rgb(pos, pos + rot[:, 2] * dist, -rot[:, 1], width, height, fov_deg,
                                     segmentation=segmentation)
