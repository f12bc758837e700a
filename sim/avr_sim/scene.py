"""The full scene: round table, object on the turntable, a Franka Panda whose hand carries the camera. ROS-free.

World frame (see ``stage``): origin at the table-top centre on the turntable axis, z up. The Panda
(pybullet_data ``franka_panda/panda.urdf``, fixed base) stands on the table at ``ARM_BASE`` facing the
object. The camera is held between the open fingers; its optical frame (z forward along the optical
axis, x right, y down in the image) sits ``CAMERA_IN_HAND`` m along the hand's z axis, in front of the
fingertips, so neither the fingers nor the camera body appear in the image.

A relative viewpoint (azimuth a, elevation e in the object frame) is reached by the turntable (yaw
psi) and the arm (the camera at world azimuth a + psi): the arm keeps the camera inside its working
sector ``ARM_SECTOR_DEG`` of world azimuths (where it reaches every elevation in [10, 80] degrees and
stays out of the view); when a target falls outside, the turntable turns so that the camera goes back
to the sector centre. The arm so never crosses its base and the whole band is reachable at every
azimuth.
"""
from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence

import numpy as np
import pybullet as p
import pybullet_data
from scipy.spatial.transform import Rotation

from avr_nodes.core.kinematics import look_at as look_at_rotation  # the one look-at (the driver's IK uses it too)
from avr_nodes.core.kinematics import spherical_offset
from avr_nodes.core.kinematics import viewpoint_of as relative_pose

from . import assets
from .ik import DLSIK, IKError, IKResult
from .objects import ObjectSet
from .stage import Stage

ARM_BASE_DISTANCE = 0.60  # m from the turntable axis
ARM_BASE_AZIMUTH_DEG = 180.0  # the base stands on the -x side of the object
ARM_SECTOR_DEG = (115.0, 155.0)  # world azimuths of the camera that the arm serves
ARM_HOME_AZIMUTH_DEG = 135.0
HAND_LINK = 8  # panda_hand
ARM_JOINTS = tuple(range(7))
FINGER_JOINTS = (9, 10)
FINGER_OPENING = 0.04  # m per finger: the camera body fits between them
CAMERA_IN_HAND = 0.12  # m along the hand z axis: the optical centre
CAMERA_BODY_HALF = (0.03, 0.03, 0.022)  # m: the camera housing (behind the optical centre)
# The optical frame is the hand frame turned by this angle about the hand's z axis: with it the arm reaches the
# band in comfortable postures (smallest joint-limit margin 0.045 rad on the sector; 0 deg gives 0.0).
CAMERA_ROLL_IN_HAND_DEG = 270.0
TURNTABLE_JOINT = "turntable_joint"
ARM_MESHES = ("coarse", "full")


def panda_urdf(arm_meshes: str, cache_dir: str | os.PathLike[str] | None) -> str:
    """The Panda URDF: ``full`` = pybullet_data's (visual meshes ~100k triangles), ``coarse`` = the same robot
    drawn with its collision meshes (~3.5k triangles; same kinematics). The arm never shows in the camera
    image, so both give the same image bytes; ``coarse`` renders about 7x faster."""
    folder = os.path.join(pybullet_data.getDataPath(), "franka_panda")
    urdf = os.path.join(folder, "panda.urdf")
    if not os.path.exists(urdf):
        raise FileNotFoundError(f"{urdf} is missing; reinstall the pybullet package")
    if arm_meshes == "full":
        return urdf
    if arm_meshes != "coarse":
        raise ValueError(f"arm_meshes must be one of {ARM_MESHES}, got {arm_meshes!r}")
    meshes = os.path.join(folder, "meshes")
    with open(urdf, encoding="utf-8") as fh:
        text = fh.read()
    text = text.replace("package://meshes/visual/", meshes + "/collision/").replace("package://meshes/", meshes + "/")
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    return str(assets.write_text(assets.asset_dir(cache_dir) / f"panda_coarse_{digest}.urdf", text))


def in_sector(world_azimuth_deg: float, sector: Sequence[float] = ARM_SECTOR_DEG) -> bool:
    a = float(np.mod(world_azimuth_deg, 360.0))
    return sector[0] - 1e-9 <= a <= sector[1] + 1e-9


class Scene:
    """Stage + arm in one pybullet client. ``reach(azimuth, elevation)`` moves turntable and arm there."""

    def __init__(self, client: int, object_set: ObjectSet, radius: float, background: str = "uniform",
                 background_seed: int = 0, cache_dir: str | os.PathLike[str] | None = None, ik_seed: int = 0,
                 arm_meshes: str = "coarse") -> None:
        self.client = client
        self.radius = float(radius)
        self.stage = Stage(client, object_set, background, background_seed, cache_dir, table_legs=True)
        b = np.radians(ARM_BASE_AZIMUTH_DEG)
        self.arm_base = np.array([ARM_BASE_DISTANCE * np.cos(b), ARM_BASE_DISTANCE * np.sin(b), 0.0])
        urdf = panda_urdf(arm_meshes, cache_dir)
        self.robot = p.loadURDF(urdf, self.arm_base.tolist(), p.getQuaternionFromEuler([0, 0, b + np.pi]),
                                useFixedBase=True, physicsClientId=client)
        self.joint_names = [p.getJointInfo(self.robot, j, physicsClientId=client)[1].decode()
                            for j in (*ARM_JOINTS, *FINGER_JOINTS)]
        for j in FINGER_JOINTS:
            p.resetJointState(self.robot, j, FINGER_OPENING, physicsClientId=client)
        tool_rot = Rotation.from_euler("z", CAMERA_ROLL_IN_HAND_DEG, degrees=True).as_matrix()
        self.ik = DLSIK(client, self.robot, HAND_LINK, ARM_JOINTS, [0.0, 0.0, CAMERA_IN_HAND], tool_rot,
                        seed=ik_seed, validate=self._clear_of_table)
        housing = p.createVisualShape(p.GEOM_BOX, halfExtents=list(CAMERA_BODY_HALF), rgbaColor=[0.12, 0.12, 0.14, 1],
                                      visualFramePosition=[0, 0, -CAMERA_BODY_HALF[2] - 0.006], physicsClientId=client)
        lens = p.createVisualShape(p.GEOM_CYLINDER, radius=0.014, length=0.006, rgbaColor=[0.05, 0.05, 0.3, 1],
                                   visualFramePosition=[0, 0, -0.003], physicsClientId=client)
        self.camera_body = p.createMultiBody(
            0.0, -1, housing, linkMasses=[0.0], linkCollisionShapeIndices=[-1], linkVisualShapeIndices=[lens],
            linkPositions=[[0, 0, 0]], linkOrientations=[[0, 0, 0, 1]], linkInertialFramePositions=[[0, 0, 0]],
            linkInertialFrameOrientations=[[0, 0, 0, 1]], linkParentIndices=[0], linkJointTypes=[p.JOINT_FIXED],
            linkJointAxis=[[0, 0, 1]], physicsClientId=client)
        self.q: np.ndarray | None = None
        self.last_ik: IKResult | None = None
        self.go_home()
        assert self.q is not None
        self.home_q: np.ndarray = self.q.copy()
        # deterministic warm starts for resets: a chain of solutions down and up the sector-centre meridian
        self._seed_elevations: np.ndarray = np.arange(5.0, 86.0, 5.0)
        seeds: dict[float, np.ndarray] = {}
        for chain in (np.arange(45.0, 4.0, -5.0), np.arange(45.0, 86.0, 5.0)):
            self.q = self.home_q.copy()
            for el in chain:
                seeds[float(el)] = self.reach_world(ARM_HOME_AZIMUTH_DEG, float(np.clip(el, 8.0, 82.0))).q.copy()
        self._seed_q: np.ndarray = np.stack([seeds[float(e)] for e in self._seed_elevations])
        self.rest()

    def rest(self, elevation_deg: float = 45.0) -> None:
        """Back to a fixed configuration (turntable 0, the arm at the stored solution nearest ``elevation_deg``
        on the sector centre), so what follows does not depend on the history (same seed, same images)."""
        self.stage.set_yaw(0.0)
        i = int(np.argmin(np.abs(self._seed_elevations - elevation_deg)))
        self.q = self._seed_q[i].copy()
        self.ik.set_joints(self.q)
        self.place_camera_body()

    def _clear_of_table(self, q: np.ndarray) -> bool:
        """No arm link above the shoulder (link 2 on) within 5 mm of the table top."""
        pts = p.getClosestPoints(self.robot, self.stage.table, 0.005, physicsClientId=self.client)
        return not any(pt[3] >= 1 for pt in pts)

    def go_home(self) -> None:
        """Camera at the sector centre, elevation 45 degrees, turntable at 0."""
        self.stage.set_yaw(0.0)
        self.reach_world(ARM_HOME_AZIMUTH_DEG, 45.0)

    # ------------------------------------------------------------------ motion
    def reach_world(self, world_azimuth_deg: float, elevation_deg: float) -> IKResult:
        """Move the arm so the camera sits at the world viewpoint, looking at the hemisphere centre."""
        eye = self.stage.centre + spherical_offset(world_azimuth_deg, elevation_deg, self.radius)
        rot = look_at_rotation(eye, self.stage.centre)
        result = self.ik.solve(eye, rot, self.q)
        self.q = result.q
        self.last_ik = result
        self.place_camera_body()
        return result

    def reach(self, azimuth_deg: float, elevation_deg: float) -> IKResult:
        """Reach the object-frame viewpoint: keep the turntable if the arm can serve it, else turn it."""
        yaw = self.stage.yaw_deg
        world = azimuth_deg + yaw
        if not in_sector(world):
            yaw = float(np.mod(ARM_HOME_AZIMUTH_DEG - azimuth_deg, 360.0))
            world = ARM_HOME_AZIMUTH_DEG
        old_yaw = self.stage.yaw_deg
        self.stage.set_yaw(yaw)
        try:
            return self.reach_world(world, elevation_deg)
        except IKError:
            self.stage.set_yaw(old_yaw)
            if self.q is not None:
                self.ik.set_joints(self.q)
            raise

    def place_camera_body(self) -> None:
        """Put the camera housing at the camera pose of the hand (after the arm joints were set directly)."""
        pos, rot = self.camera_pose_matrix()
        p.resetBasePositionAndOrientation(self.camera_body, pos.tolist(), Rotation.from_matrix(rot).as_quat().tolist(),
                                          physicsClientId=self.client)

    # ------------------------------------------------------------------ state
    def camera_pose_matrix(self) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) and rotation (3, 3) of the camera optical frame (x right, y down, z forward)."""
        return self.ik.tool_pose()

    def relative_viewpoint(self) -> tuple[float, float, float]:
        """(azimuth, elevation, radius) of the camera in the object frame, from the arm's forward kinematics."""
        pos, _ = self.camera_pose_matrix()
        return relative_pose(pos, self.stage.centre, self.stage.yaw_deg)

    def velocity_limits(self) -> np.ndarray:
        """The URDF's velocity limits of arm joints 1-7 (rad/s)."""
        return np.array([p.getJointInfo(self.robot, j, physicsClientId=self.client)[11] for j in ARM_JOINTS])

    def joint_positions(self) -> np.ndarray:
        """Arm joints 1-7 and fingers (rad, m), then the turntable (rad)."""
        states = p.getJointStates(self.robot, [*ARM_JOINTS, *FINGER_JOINTS], physicsClientId=self.client)
        yaw = np.radians(self.stage.yaw_deg)
        return np.array([s[0] for s in states] + [float(np.arctan2(np.sin(yaw), np.cos(yaw)))])

    def render(self, width: int, height: int, fov_deg: float, shift_px: tuple[float, float] = (0.0, 0.0),
               segmentation: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """The camera image (RGB) from the reached camera pose (and the segmentation mask when asked)."""
        pos, rot = self.camera_pose_matrix()
        dist = float(np.linalg.norm(self.stage.centre - pos))
        target = pos + rot[:, 2] * dist
        up = -rot[:, 1]
        return self.stage.render_rgb(pos, target, up, width, height, fov_deg, shift_px=shift_px,
                                     segmentation=segmentation)
