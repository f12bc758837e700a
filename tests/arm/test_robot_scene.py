"""The stand-in robot's scene for any arm configuration (``avr_sim.arm_scene``) and its trajectory playback
(``avr_sim.playback``): the arm stands where the configuration's kinematics says, the camera renders from the
kinematics' camera frame, the arm is never in the image, the shipped Panda's images are today's, and trajectories
are played back through every point."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from avr_nodes.core.arm_config import load_arm_config
from avr_nodes.core.kinematics import IKFailed, look_at, spherical_offset

pytestmark = pytest.mark.sim

#: an iiwa without a turntable, written by this test (independent of the shipped iiwa_fixed)
IIWA = {
    "urdf": "pybullet_data://kuka_iiwa/model.urdf",
    "arm_joints": [f"lbr_iiwa_joint_{i}" for i in range(1, 8)],
    "tool_link": "lbr_iiwa_link_7",
    "camera_mount": {"xyz": [0.0, 0.0, 0.05], "rpy_deg": [0.0, 0.0, 0.0]},
    "base": {"xyz": [-0.8, 0.05, 0.0], "yaw_deg": 10.0},
    "centre_height": 0.05,
    "reach": {"elevation_deg": [10.0, 80.0], "radius": [0.25, 0.45], "home_azimuth_deg": 180.0},
    "velocity_scale": 0.1,
    "ik": {"home_start_rad": [0.0, 0.6, 0.0, -1.6, 0.0, 0.9, 0.0]},
}


@pytest.fixture(scope="module")
def iiwa_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("arm") / "iiwa_test.yaml"
    path.write_text(yaml.safe_dump(IIWA))
    return path


def _simulation(arm_config, object_set="cups", cache=None, arm_meshes="coarse"):
    pytest.importorskip("pybullet")
    from avr_sim.robot_node import ArmSimulation

    return ArmSimulation(object_set, str(arm_config), cache_dir=cache, arm_meshes=arm_meshes)


def _ids(mask):
    return set(np.unique(np.where(mask >= 0, mask & ((1 << 24) - 1), -1)).tolist())


def _views(kin, azimuths, elevations, radius):
    """(azimuth, elevation, joints) of the views the arm reaches, from its home configuration."""
    out = []
    for az in azimuths:
        for el in elevations:
            eye = kin.centre + spherical_offset(az, el, radius)
            try:
                out.append((az, el, kin.solve(eye, look_at(eye, kin.centre), kin.home_q)))
            except IKFailed:
                continue
    return out


@pytest.mark.parametrize("name", ["iiwa", "iiwa_fixed"])
def test_the_arm_stands_where_its_kinematics_says_and_is_never_in_the_image(name, iiwa_file, tmp_path):
    """For every reachable view on a grid (the shipped iiwa_fixed: across its reach, both radii): pybullet's tool
    link carries the camera frame the kinematics computes (within 1e-6 m / 1e-6), the camera looks at the
    hemisphere centre, and no pixel of a segmentation render shows the arm or the camera housing (the arm drawn by
    its visual meshes, and coarse)."""
    import pybullet as p
    from scipy.spatial.transform import Rotation

    config = iiwa_file if name == "iiwa" else "iiwa_fixed"
    cfg = load_arm_config(config)
    assert cfg.turntable_joint is None
    views = None
    for meshes in ("full", "coarse"):
        with _simulation(config, cache=tmp_path, arm_meshes=meshes) as sim:
            scene = sim.scene
            kin = scene.kinematics
            assert scene.movable == list(cfg.arm_joints) and scene.joint_names == list(cfg.arm_joints)
            if views is None:
                views = (_views(kin, range(120, 241, 20), (10.0, 30.0, 60.0), 0.4) if name == "iiwa" else
                         [v for r in cfg.reach_radius for v in _views(kin, range(130, 231, 25), (10.0, 35.0, 60.0), r)])
            assert len(views) >= 12, f"only {len(views)} reachable views on the grid"
            tool = scene.joint_index[cfg.arm_joints[-1]]
            mount = Rotation.from_euler("xyz", cfg.camera_rpy_deg, degrees=True)
            for az, el, q in views:
                scene.set_arm(q)
                ls = p.getLinkState(scene.robot, tool, computeForwardKinematics=True, physicsClientId=sim.client)
                rot = Rotation.from_quat(ls[5])
                pos, cam = scene.camera_pose()
                assert np.allclose(np.asarray(ls[4]) + rot.apply(cfg.camera_xyz), pos, atol=1e-6)
                assert np.allclose((rot * mount).as_matrix(), cam, atol=1e-6)
                axis = (kin.centre - pos) / np.linalg.norm(kin.centre - pos)
                assert float(cam[:, 2] @ axis) > np.cos(np.radians(1.0))
                _, mask = scene.render(96, 96, 30.0, segmentation=True)
                seen = _ids(mask)
                assert scene.robot not in seen and scene.camera_body not in seen, (meshes, az, el)
                assert scene.stage.object_body in seen, (meshes, az, el)


def test_the_shipped_panda_images_are_todays(tmp_path):
    """The Panda configuration with its turntable: the scene renders from the kinematics' camera frame, which is
    the old scene's (pybullet's forward kinematics of the hand) within 1e-6 m; the images are the old scene's
    except for edge pixels that the two forward kinematics' sub-micrometre difference flips (at most 8 of 9216)."""
    from avr_sim.simulator import Simulator

    legacy = Simulator("cups", width=96, height=96, cache_dir=tmp_path)
    try:
        with _simulation("panda_turntable", cache=tmp_path) as sim:
            scene = sim.scene
            assert scene.turntable == "turntable_joint"
            assert sim.scene.joint_names == legacy.joint_state()[0]  # the same joint_states names, in order
            rng = np.random.default_rng(3)
            identical = 0
            for _ in range(12):
                az, el, yaw = rng.uniform(115.0, 155.0), rng.uniform(10.0, 80.0), rng.uniform(-np.pi, np.pi)
                legacy.scene.stage.set_yaw(np.degrees(yaw))
                legacy.scene.reach_world(az, el)
                scene.set_arm(legacy.scene.q)
                scene.set_turntable(yaw)
                old_pos, _ = legacy.scene.camera_pose_matrix()
                assert np.allclose(scene.camera_pose()[0], old_pos, atol=1e-6)
                assert scene.stage.yaw_deg == pytest.approx(legacy.scene.stage.yaw_deg)
                old, _ = legacy.scene.render(96, 96, 30.0)
                new, _ = scene.render(96, 96, 30.0)
                differ = int(np.any(old != new, axis=2).sum())
                assert differ <= 8
                identical += differ == 0
            assert identical >= 6
    finally:
        legacy.close()


def test_without_a_turntable_a_placement_turns_the_object_on_the_table(iiwa_file, tmp_path):
    import pybullet as p

    with _simulation(iiwa_file, cache=tmp_path) as sim:
        scene = sim.scene
        with pytest.raises(ValueError, match="has no turntable"):
            scene.set_turntable(0.5)
        before, _ = scene.render(64, 64, 30.0)
        assert scene.place("B2", 40.0) == pytest.approx(40.0)
        pos, quat = p.getBasePositionAndOrientation(scene.stage.object_body, physicsClientId=sim.client)
        assert np.allclose(pos, 0.0) and p.getEulerFromQuaternion(quat)[2] == pytest.approx(np.radians(40.0))
        assert scene.place("A1") == 0.0  # no yaw given: as placed without one
        again, _ = scene.render(64, 64, 30.0)
        assert np.array_equal(before, again)


def test_an_object_set_file_and_an_arm_configuration_file_are_loaded(iiwa_file, tmp_path):
    sets = tmp_path / "toys4.yaml"
    sets.write_text(yaml.safe_dump({"name": "toys4", "classes": [
        {"name": f"toy{i}", "mesh": f"pybullet_data:random_urdfs/{n:03d}/{n:03d}.obj", "size_m": 0.1,
         "rgba": [0.2 * i, 0.5, 0.7, 1.0]} for i, n in enumerate((120, 121, 122, 123))]}))
    with _simulation(iiwa_file, object_set=str(sets), cache=tmp_path) as sim:
        assert sim.scene.stage.object_set.class_names == ("toy0", "toy1", "toy2", "toy3")
        _, mask = sim.scene.render(64, 64, 30.0, segmentation=True)
        assert sim.scene.stage.object_body in _ids(mask)


def test_the_coarse_urdf_draws_collision_geometry_with_absolute_mesh_paths(tmp_path):
    import xml.etree.ElementTree as ET

    from avr_sim.arm_scene import arm_urdf

    cfg = load_arm_config("panda_turntable")
    coarse = arm_urdf(cfg.urdf, "coarse", tmp_path)
    assert arm_urdf(cfg.urdf, "full", tmp_path) == cfg.urdf
    root = ET.parse(coarse).getroot()
    meshes = [m.get("filename") for m in root.iter("mesh")]
    assert meshes and all(str(m).startswith("/") for m in meshes)
    drawn = [m.get("filename") for v in root.iter("visual") for m in v.iter("mesh")]
    assert drawn and not any("/visual/" in str(m) for m in drawn)
    with pytest.raises(ValueError, match="arm_meshes must be one of"):
        arm_urdf(cfg.urdf, "fine", tmp_path)


# ---------------------------------------------------------------------------------------------- playback
def test_playback_passes_every_point_with_its_velocity():
    from avr_sim.playback import Playback

    times = np.array([0.5, 1.0, 2.0])
    pos = np.array([[0.2, -0.1], [0.5, 0.3], [0.4, 1.0]])
    vel = np.array([[0.6, 0.4], [0.2, 0.9], [0.0, 0.0]])
    pb = Playback.from_points(np.zeros(2), None, times, pos, vel)
    assert pb.duration == 2.0 and np.allclose(pb.at(0.0), 0.0)
    for t, q, v in zip(times, pos, vel):
        assert np.allclose(pb.at(t), q) and np.allclose(pb.velocity(t - 1e-9), v, atol=1e-6)
    assert np.allclose(pb.at(5.0), pos[-1]) and np.allclose(pb.velocity(5.0), 0.0)
    # the velocity is the derivative of the position
    t = np.linspace(0.01, 1.99, 57)
    numeric = np.array([(pb.at(x + 1e-6) - pb.at(x - 1e-6)) / 2e-6 for x in t])
    assert np.allclose(numeric, [pb.velocity(x) for x in t], atol=1e-5)
    # scaled in time: the same curve, twice as fast
    fast = Playback.from_points(np.zeros(2), None, times, pos, vel, time_scale=0.5)
    assert fast.duration == 1.0 and all(np.allclose(fast.at(x / 2), pb.at(x)) for x in t)
    assert np.allclose(fast.velocity(0.3), 2 * pb.velocity(0.6))


def test_playback_without_velocities_is_linear_and_time_scale_zero_jumps():
    from avr_sim.playback import Playback

    pb = Playback.from_points(np.array([1.0]), None, np.array([1.0, 3.0]), np.array([[2.0], [0.0]]), None)
    assert pb.at(0.5)[0] == pytest.approx(1.5) and pb.at(2.0)[0] == pytest.approx(1.0)
    assert pb.velocity(2.5)[0] == pytest.approx(-1.0)
    at_once = Playback.from_points(np.array([1.0]), None, np.array([1.0, 3.0]), np.array([[2.0], [0.0]]), None, 0.0)
    assert at_once.duration == 0.0 and at_once.at(0.0)[0] == 0.0
    # a first point at time 0 is the start itself
    start = Playback.from_points(np.array([9.0]), None, np.array([0.0, 1.0]), np.array([[1.0], [2.0]]), None)
    assert start.at(0.0)[0] == 1.0 and start.at(0.5)[0] == pytest.approx(1.5)
    with pytest.raises(ValueError, match="needs N times"):
        Playback.from_points(np.zeros(1), None, np.array([1.0, 2.0]), np.zeros((3, 1)), None)


def test_the_urdf_may_be_a_file_beside_the_configuration(tmp_path):
    """A copy of the iiwa's URDF and meshes in the user's folder, named relative to the configuration file."""
    import shutil

    import pybullet_data

    folder = tmp_path / "my_arm"
    shutil.copytree(f"{pybullet_data.getDataPath()}/kuka_iiwa", folder / "kuka")
    config = folder / "arm.yaml"
    config.write_text(yaml.safe_dump({**IIWA, "urdf": "kuka/model.urdf"}))
    for meshes in ("coarse", "full"):
        with _simulation(config, cache=tmp_path / "cache", arm_meshes=meshes) as sim:
            assert str(sim.scene.config.urdf).startswith(str(folder))
            pos, _ = sim.scene.camera_pose()
            assert np.linalg.norm(pos - sim.scene.kinematics.centre) == pytest.approx(0.35, abs=0.01)  # home view
