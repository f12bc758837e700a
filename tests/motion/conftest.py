"""Arms for the motion tests (pure core: pinocchio, coal, OMPL, toppra; no rclpy, no pybullet): the shipped Panda
with its turntable and the shipped KUKA iiwa without one (``iiwa_fixed``, pybullet_data's URDF), each with its
kinematics, a default planning scene and two reachable views."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest

from avr_nodes.core.arm_config import ArmConfig, load_arm_config
from avr_nodes.core.collision import CollisionChecker
from avr_nodes.core.kinematics import ArmKinematics, IKFailed, look_at, spherical_offset, viewpoint_of
from avr_nodes.core.planning_scene import PlanningSceneConfig


@dataclass
class Arm:
    """One arm for the tests: its configuration, kinematics, default-scene checker and two free views."""

    name: str
    config: ArmConfig
    kinematics: ArmKinematics
    checker: CollisionChecker
    view_a: np.ndarray
    view_b: np.ndarray

    def checker_with(self, **scene) -> CollisionChecker:
        return CollisionChecker(self.kinematics, PlanningSceneConfig(**scene))

    def link_position(self, q: np.ndarray, link: str) -> np.ndarray:
        """Workcell position of a link frame's origin at arm joints ``q``."""
        model = self.checker.model
        data = model.createData()
        pin.framesForwardKinematics(model, data, np.asarray(q, np.float64))
        k = self.kinematics
        return k.base_position + k.base_rotation @ data.oMf[model.getFrameId(link)].translation


def _views(k: ArmKinematics, checker: CollisionChecker) -> tuple[np.ndarray, np.ndarray]:
    """Two collision-free views 30-50 degrees of azimuth apart around the camera's view at home."""
    cfg = k.config
    pos, _ = k.camera_pose(k.home_q)
    az0, _, _ = viewpoint_of(pos, k.centre, 0.0)
    radius = float(np.mean(cfg.reach_radius))
    found = []
    for d_az in (-20.0, 20.0, -15.0, 15.0, -25.0, 25.0, -10.0, 10.0):
        eye = k.centre + spherical_offset(az0 + d_az, 30.0, radius)
        try:
            q = k.solve(eye, look_at(eye, k.centre), k.home_q)
        except IKFailed:
            continue
        if not checker.contacts(q):
            found.append((d_az, q))
    for i, (da, qa) in enumerate(found):
        for db, qb in found[i + 1:]:
            if 30.0 <= abs(da - db) <= 50.0:
                return qa, qb
    pytest.fail(f"{cfg.source}: no two free views 30-50 degrees apart near the home view (azimuth {az0:.1f})")


def _arm(name: str, path: str) -> Arm:
    cfg = load_arm_config(path)
    k = ArmKinematics(cfg)
    checker = CollisionChecker(k, PlanningSceneConfig())
    qa, qb = _views(k, checker)
    return Arm(name, cfg, k, checker, qa, qb)


@pytest.fixture(scope="session")
def panda() -> Arm:
    return _arm("panda", "panda_turntable")


@pytest.fixture(scope="session")
def iiwa() -> Arm:
    return _arm("iiwa", "iiwa_fixed")


@pytest.fixture(params=["panda", "iiwa"])
def arm(request) -> Arm:
    return request.getfixturevalue(request.param)
