"""The one rule for moves that leave the pose space (core.types.PoseSpace.wrap): the Simulator executes them to
the reflected pose like the core's RenderEnvironment, and the arm actually reaches that pose."""
from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

pytest.importorskip("pybullet")

from avr_nodes.core.episode import RenderEnvironment  # noqa: E402
from avr_nodes.core.types import MAX_MOVE_DEG, PoseSpace  # noqa: E402
from avr_sim.scene import look_at_rotation  # noqa: E402
from avr_sim.simulator import Simulator  # noqa: E402

pytestmark = pytest.mark.sim

#: (start, move, the reflected target without noise): over the top, under the bottom, both with an azimuth wrap
LEAVING = [([10.0, 30.0], [0.0, 60.0], [10.0, 70.0]),  # 90 -> 80 - 10
           ([350.0, 15.0], [30.0, -20.0], [20.0, 25.0]),  # -5 -> 10 + 15
           ([200.0, 75.0], [-250.0, 20.0], [310.0, 65.0]),  # 95 -> 80 - 15
           ([90.0, 12.0], [0.0, -75.0], [90.0, 77.0])]  # -63 -> reflected twice: 83 at the bottom, 77 at the top


@pytest.fixture
def cache(tmp_path):
    return tmp_path / "cache"


def _check_reached(sim: Simulator, want: np.ndarray) -> None:
    """The camera is where the arm should have put it (forward kinematics, not the IK's word), joints in limits."""
    d = sim.space.difference(sim.true_pose, want)
    assert np.all(np.abs(d) < 0.5), (sim.true_pose, want)
    stage = sim.scene.stage
    ideal = stage.world_viewpoint(float(want[0]), float(want[1]), sim.radius)
    pos, quat = sim.camera_pose()
    rot = np.asarray(p.getMatrixFromQuaternion(quat.tolist())).reshape(3, 3)
    axis = look_at_rotation(ideal, stage.centre)[:, 2]
    assert float(np.linalg.norm(pos - ideal)) <= 0.01
    assert float(np.degrees(np.arccos(np.clip(rot[:, 2] @ axis, -1, 1)))) <= 1.0
    q = sim.joint_state()[1][:7]
    assert np.all(q >= sim.scene.ik.lower - 1e-9) and np.all(q <= sim.scene.ik.upper + 1e-9)


def test_a_move_leaving_the_band_goes_to_the_reflected_pose_and_the_arm_reaches_it(cache):
    with Simulator("cups", dims=2, motion_sigma_deg=0.0, width=16, height=16, cache_dir=cache) as sim:
        for start, move, want in LEAVING:
            sim.reset(0, start)
            image = sim.move(move)  # once a ValueError "outside the allowed band"
            assert image.shape == (16, 16)
            np.testing.assert_allclose(sim.target_pose, want, atol=1e-9)
            np.testing.assert_allclose(sim.target_pose, PoseSpace(2).wrap(np.add(start, move)), atol=1e-9)
            _check_reached(sim, np.asarray(want))


def test_the_simulator_and_the_core_environment_execute_the_same_moves(cache):
    """Same seed, same noisy moves (many of them leaving the band): the same poses in both environments."""
    space = PoseSpace(2)
    moves = np.random.default_rng(3).uniform([-180.0, -60.0], [180.0, 60.0], (12, 2))
    with Simulator("cups", dims=2, motion_sigma_deg=[2.0, 1.5], width=16, height=16, seed=7, cache_dir=cache) as sim:
        core = RenderEnvironment(lambda name, pose: np.zeros((4, 4), np.uint8), sim.class_names, space,
                                 motion_sigma=[2.0, 1.5], rng=7)
        sim.reset(1, [40.0, 20.0])
        core.reset(1, np.array([40.0, 20.0]))
        left = 0
        for a in moves:
            left += not space.contains(core.true_pose + a)
            sim.move(a)
            core.move(a)
            np.testing.assert_allclose(sim.target_pose, core.true_pose, atol=1e-9)
            _check_reached(sim, core.true_pose)
        assert left >= 3  # the rule was exercised


def test_real_faults_are_still_refused_and_nothing_moves(cache):
    with Simulator("cups", dims=2, motion_sigma_deg=0.0, width=16, height=16, cache_dir=cache) as sim:
        sim.reset(0, [10.0, 30.0])
        before = sim.true_pose
        for bad, message in (([0.0, 1e6], "beyond"), ([MAX_MOVE_DEG + 1.0, 0.0], "beyond"),
                             ([np.nan, 0.0], "finite"), ([1.0], "component")):
            with pytest.raises(ValueError, match=message):
                sim.move(bad)
            np.testing.assert_allclose(sim.true_pose, before)
    env = RenderEnvironment(lambda name, pose: np.zeros((4, 4), np.uint8), ("a",), PoseSpace(2), motion_sigma=0.0)
    env.reset(0, np.array([0.0, 30.0]))
    with pytest.raises(ValueError, match="beyond"):
        env.move(np.array([0.0, -1e6]))
    env.move(np.array([0.0, 60.0]))
    np.testing.assert_allclose(env.true_pose, [0.0, 70.0])
