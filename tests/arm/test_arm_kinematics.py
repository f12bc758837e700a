"""core.kinematics on the shipped Panda + turntable configuration: FK equals avr_sim's scene, IK inside the limits,
an unreachable viewpoint goes to the nearest reachable one and says so."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.arm_config import load_arm_config
from avr_nodes.core.kinematics import ArmKinematics


@pytest.fixture(scope="module")
def arm():
    return ArmKinematics(load_arm_config())


def test_forward_kinematics_equals_the_simulator_scene(arm):
    pytest.importorskip("pybullet")
    from avr_sim.simulator import Simulator

    with Simulator("cups", radius=0.4, fixed_elevation=20.0) as sim:
        sim.reset(0, [30.0])
        _, q = sim.joint_state()
        pos, rot = sim.scene.camera_pose_matrix()
    p2, r2 = arm.camera_pose(q[:7])
    assert np.abs(pos - p2).max() < 1e-6 and np.abs(rot - r2).max() < 1e-5


@pytest.mark.parametrize("az,el", [(0.0, 10.0), (135.0, 45.0), (250.0, 80.0), (339.5, 20.0)])
def test_ik_reaches_band_viewpoints_inside_the_joint_limits(arm, az, el):
    r = arm.reach(az, el, 0.4, 0.0, arm.home_q)
    assert r.exact, r.note
    assert not arm.within_limits(r.q)
    assert abs((r.reached[0] - az + 180) % 360 - 180) < 0.05 and abs(r.reached[1] - el) < 0.05


def test_an_unreachable_viewpoint_goes_to_the_nearest_reachable_one(arm):
    r = arm.reach(30.0, 20.0, 0.60, 0.0, arm.home_q)  # beyond the reachability map's radius 0.45
    assert not r.exact and "reachability map" in r.note
    assert abs(r.reached[2] - 0.45) < 0.01 and abs(r.reached[1] - 20.0) < 0.1
