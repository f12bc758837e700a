"""The full simulator: determinism, reach of the band, motion noise, segmentation, errors."""
from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

pytest.importorskip("pybullet")

from avr_nodes.core.types import PoseSpace  # noqa: E402
from avr_sim.ik import IKError  # noqa: E402
from avr_sim.scene import look_at_rotation  # noqa: E402
from avr_sim.simulator import Simulator, SimulatorError, simulator_arguments  # noqa: E402
from avr_sim.views import ModelViewRenderer  # noqa: E402

pytestmark = pytest.mark.sim


@pytest.fixture
def cache(tmp_path):
    return tmp_path / "cache"


def test_node_parameters_become_simulator_arguments():
    """One translation of the simulator node's parameters (the node's "unset" values become the defaults; a size
    given as width / height, the planner's names, before the scenario file's image_width / image_height)."""
    node = {"object_set": "figures", "object": "", "seed": 3, "motion_sigma_deg": [1.0], "width": 0,
            "image_width": 32, "height": 48, "image_height": 64, "radius": 0.0, "dims": 2, "fixed_elevation_deg": 30.0,
            "elevation_min_deg": 20.0, "elevation_max_deg": 70.0, "encoding": "bgr8", "cache_dir": ""}
    assert simulator_arguments(node) == {
        "object_set": "figures", "object": None, "seed": 3, "motion_sigma_deg": [1.0], "width": 32, "height": 48,
        "radius": None, "dims": 2, "fixed_elevation": 30.0, "elevation_range": (20.0, 70.0), "encoding": "rgb8",
        "cache_dir": None}
    assert simulator_arguments({}) == {}


def test_the_simulator_works_in_the_cores_pose_space(cache):
    with Simulator("cups", dims=2, elevation_range=(20.0, 60.0), cache_dir=cache) as sim:
        assert sim.space == PoseSpace(2, (20.0, 60.0))
    with pytest.raises(TypeError):
        Simulator("cups", motion_sigma=1.0, cache_dir=cache)  # the old alias is gone: motion_sigma_deg


def test_same_seed_same_bytes(cache):
    kw = dict(dims=2, motion_sigma_deg=[2.0, 1.5], image_noise_sigma=4.0, object_shift_px=16.0, cache_dir=cache)
    runs = []
    for _ in range(2):
        with Simulator("figures", seed=11, **kw) as sim:
            imgs = [sim.reset(1, [30.0, 40.0])]
            poses = []
            for a in ([10.0, 5.0], [-20.0, 0.0], [90.0, -10.0]):
                imgs.append(sim.move(a))
                poses.append(sim.true_pose)
            runs.append(([i.tobytes() for i in imgs], np.array(poses)))
    assert runs[0][0] == runs[1][0]
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    with Simulator("figures", seed=12, **kw) as sim:
        sim.reset(1, [30.0, 40.0])
        other = sim.move([10.0, 5.0]).tobytes()
    assert other != runs[0][0][1]


@pytest.mark.slow
def test_every_grid_viewpoint_is_reached_without_arm_in_view(cache):
    """10-degree grid of the band [10, 80]: camera within 1 cm and 1 deg of the ideal viewpoint, joints
    inside their limits, no arm or camera-housing pixel in the segmentation mask."""
    with Simulator("cups", dims=2, width=32, height=32, motion_sigma_deg=0.0, cache_dir=cache) as sim:
        lower, upper = sim.scene.ik.lower, sim.scene.ik.upper
        arm_ids = set(sim.arm_body_ids)
        worst_pos = worst_axis = 0.0
        for el in range(10, 81, 10):
            for az in range(0, 360, 10):
                sim.reset(0, [az, el])
                stage = sim.scene.stage
                ideal = stage.world_viewpoint(az, el, sim.radius)
                pos, quat = sim.camera_pose()
                rot = np.asarray(p.getMatrixFromQuaternion(quat.tolist())).reshape(3, 3)
                want = look_at_rotation(ideal, stage.centre)[:, 2]
                pos_err = float(np.linalg.norm(pos - ideal))
                axis_err = float(np.degrees(np.arccos(np.clip(rot[:, 2] @ want, -1, 1))))
                worst_pos, worst_axis = max(worst_pos, pos_err), max(worst_axis, axis_err)
                assert pos_err <= 0.01 and axis_err <= 1.0, (az, el, pos_err, axis_err)
                d_az = (sim.true_pose[0] - az + 180.0) % 360.0 - 180.0
                assert abs(d_az) < 0.5 and abs(sim.true_pose[1] - el) < 0.5, (az, el, sim.true_pose)
                q = sim.joint_state()[1][:7]
                assert np.all(q >= lower - 1e-9) and np.all(q <= upper + 1e-9)
                seg = sim.segmentation()
                assert not (set(np.unique(seg).tolist()) & arm_ids), (az, el)
                assert np.any(seg == stage.object_body), (az, el)
    assert worst_pos < 0.002 and worst_axis < 0.5  # the IK converges well inside the tolerance


def test_full_arm_meshes_stay_out_of_view_and_give_the_same_images(cache):
    """The coarse arm (collision meshes, the default) and the full visual meshes: no arm pixel in the extreme
    configurations (band edges, sector edges) and byte-identical camera images."""
    kw = dict(dims=2, width=48, height=48, motion_sigma_deg=0.0, image_noise_sigma=0.0, cache_dir=cache)
    with Simulator("figures", arm_meshes="full", **kw) as full, Simulator("figures", **kw) as coarse:
        ids = set(full.arm_body_ids)
        for world_az in (115.0, 135.0, 155.0):
            for el in (10.0, 45.0, 80.0):
                pose = [world_az - 135.0 + 40.0, el]  # the first reset puts the camera at the sector centre
                a = full.reset(3, pose)
                b = coarse.reset(3, pose)
                assert a.tobytes() == b.tobytes(), pose
                if world_az != 135.0:  # then move within the sector: arm only, no turntable
                    a = full.move([world_az - 135.0, 0.0])
                    b = coarse.move([world_az - 135.0, 0.0])
                    assert full.scene.stage.yaw_deg == coarse.scene.stage.yaw_deg
                    assert a.tobytes() == b.tobytes(), (world_az, el)
                assert not (set(np.unique(full.segmentation()).tolist()) & ids), (world_az, el)
    with pytest.raises(ValueError, match="arm_meshes"):
        Simulator("cups", arm_meshes="wire", cache_dir=cache)


def test_executed_noise_has_the_commanded_sigma(cache):
    sigma = np.array([2.0, 3.0])
    with Simulator("cups", dims=2, seed=5, motion_sigma_deg=sigma, width=16, height=16, cache_dir=cache) as sim:
        sim.reset(0, [0.0, 45.0])
        errors = []
        prev = sim.true_pose
        for i in range(500):
            cmd = np.array([7.0, 5.0 if sim.target_pose[1] < 45.0 else -5.0])
            now = sim.move_without_image(cmd)  # the same motion as move(), without rendering
            step = now - prev
            step[0] = (step[0] + 180.0) % 360.0 - 180.0
            errors.append(step - cmd)
            prev = now
            if i == 0:
                assert not np.allclose(sim.last_executed_action, cmd)
    std = np.std(np.array(errors), axis=0, ddof=1)
    assert np.all(np.abs(std / sigma - 1.0) < 0.10), std
    assert np.all(np.abs(np.mean(errors, axis=0)) < 0.4)


def test_one_dimensional_moves_keep_the_elevation(cache):
    with Simulator("cups", dims=1, fixed_elevation=25.0, seed=2, motion_sigma_deg=1.0, cache_dir=cache) as sim:
        img = sim.reset(2, [350.0])
        assert img.shape == (64, 64)
        sim.move([20.0])
        assert sim.true_pose.shape == (1,)
        assert abs(((sim.true_pose[0] - 10.0) + 180) % 360 - 180) < 5.0
        _, el, _ = sim.scene.relative_viewpoint()
        assert abs(el - 25.0) < 0.5


def test_simulator_image_matches_the_model_view(cache):
    """The arm, the turntable and the table add nothing to the image: it equals the model view."""
    with Simulator("cups", dims=2, motion_sigma_deg=0.0, cache_dir=cache) as sim, \
            ModelViewRenderer("cups", cache_dir=cache) as views:
        for pose in ([90.0, 20.0], [200.0, 60.0], [300.0, 35.0]):
            sim_img = sim.reset(2, pose)
            model = views.render("B1", sim.true_pose)
            assert np.mean(np.abs(sim_img.astype(int) - model.astype(int))) < 1.5, pose


def test_bad_requests_raise_and_the_simulator_keeps_working(cache):
    with Simulator("cups", dims=2, motion_sigma_deg=0.0, cache_dir=cache) as sim:
        sim.reset(0, [10.0, 30.0])
        before = sim.true_pose
        bad = [
            (lambda: sim.reset(0, [10.0, 85.0]), "outside the allowed band"),
            (lambda: sim.reset(0, [np.nan, 30.0]), "finite"),
            (lambda: sim.reset(0, [10.0]), "2 component"),
            (lambda: sim.reset(7, [10.0, 30.0]), "class_index"),
            (lambda: sim.reset("C9", [10.0, 30.0]), "not in object set"),
            (lambda: sim.move([0.0, 1e4]), "beyond"),  # a target outside the band is reflected (test_sim_moves)
            (lambda: sim.move([np.inf, 0.0]), "finite"),
            (lambda: sim.move([[1.0, 2.0], [3.0, 4.0]]), "component"),
            (lambda: sim.move("left"), "numeric"),
        ]
        for call, message in bad:
            with pytest.raises(ValueError, match=message):
                call()
            np.testing.assert_allclose(sim.true_pose, before)
        assert sim.move([5.0, 5.0]).shape == (64, 64)
        np.testing.assert_allclose(sim.true_pose, [15.0, 35.0], atol=0.1)
        names, pos = sim.joint_state()
        assert names[:7] == [f"panda_joint{i}" for i in range(1, 8)] and names[-1] == "turntable_joint"
        assert pos.shape == (10,)
    with pytest.raises(SimulatorError, match="disconnected"):
        sim.move([1.0, 0.0])
    with pytest.raises(ValueError, match="radius"):
        Simulator("cups", radius=0.9, cache_dir=cache)
    with pytest.raises(ValueError, match="motion_sigma_deg"):
        Simulator("cups", dims=2, motion_sigma_deg=[1.0, 2.0, 3.0], cache_dir=cache)


def test_crashed_client_gives_a_clear_error(cache):
    sim = Simulator("cups", cache_dir=cache)
    sim.reset(0, [0.0])
    p.disconnect(sim.client)
    with pytest.raises(SimulatorError, match="create a new Simulator"):
        sim.move([1.0])
    sim.close()


def test_ik_reports_unreachable_targets(cache):
    with Simulator("cups", cache_dir=cache) as sim:
        ik = sim.scene.ik
        q_before = ik.joint_positions()
        with pytest.raises(IKError, match="cannot reach") as info:
            ik.solve([1.5, 1.5, 0.3], np.eye(3), q_before)
        np.testing.assert_allclose(info.value.target_position, [1.5, 1.5, 0.3])
        np.testing.assert_allclose(ik.joint_positions(), q_before)  # left where it was
        assert sim.image().shape == (64, 64)


def test_camera_pose_looks_at_the_object(cache):
    with Simulator("objects10", dims=2, cache_dir=cache) as sim:
        sim.reset("mug", [123.0, 50.0])
        pos, quat = sim.camera_pose()
        rot = np.asarray(p.getMatrixFromQuaternion(quat.tolist())).reshape(3, 3)
        to_centre = sim.scene.stage.centre - pos
        assert abs(np.linalg.norm(to_centre) - sim.radius) < 0.005
        assert np.degrees(np.arccos(rot[:, 2] @ to_centre / np.linalg.norm(to_centre))) < 0.5
        assert rot[2, 1] < 0  # image y (down) points downward in the world: the image is upright
        rel, _ = sim.camera_pose_in_object_frame()
        a = np.radians(123.0)
        e = np.radians(50.0)
        np.testing.assert_allclose(rel, sim.radius * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)]),
                                   atol=0.005)


def test_reset_with_a_seed_replays_an_episode_in_the_same_simulator(cache):
    with Simulator("objects10", dims=2, motion_sigma_deg=2.0, image_noise_sigma=3.0, cache_dir=cache) as sim:
        episodes = []
        for _ in range(2):
            imgs = [sim.reset("teddy", [200.0, 25.0], seed=9).tobytes()]
            imgs += [sim.move([40.0, 10.0]).tobytes() for _ in range(4)]
            episodes.append((imgs, sim.true_pose))
        assert episodes[0][0] == episodes[1][0]
        np.testing.assert_array_equal(episodes[0][1], episodes[1][1])
