"""Travel as the arm sees it (core.travel): joint-space travel and duration of executed moves, reported by the
episode and charged by the reward's travel_cost_per_rad term (issue 18)."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.episode import RenderEnvironment, run_episode
from avr_nodes.core.fusion import ParticleFilter
from avr_nodes.core.policy import RandomPolicy
from avr_nodes.core.rewards import REWARDS, make_reward
from avr_nodes.core.scenario import Scenario
from avr_nodes.core.termination import Termination
from avr_nodes.core.travel import ArmTravel, Travel, TravelModel, joint_travel
from avr_nodes.core.types import PoseSpace

NAMES = ("p", "q")


class AzimuthModel:
    """Features (cos az, sin az, class mark): a render function and its likelihood."""

    def mean(self, classes, poses):
        az = np.deg2rad(np.asarray(poses, dtype=np.float64).reshape(len(np.atleast_1d(classes)), -1)[:, 0])
        return np.column_stack([np.cos(az), np.sin(az), np.where(np.asarray(classes).reshape(-1) == 0, 1.0, -1.0)])

    def render(self, name, pose):
        return self.mean(np.array([NAMES.index(name)]), np.asarray(pose).reshape(1, -1))[0]

    def observe(self, image):
        return np.asarray(image, dtype=np.float64)

    def log_likelihood(self, features, classes, poses):
        d = self.mean(classes, poses) - features[None, :]
        return -0.5 * np.sum(d * d, axis=1) / 0.2**2


def test_joint_travel_sums_the_joints_and_the_wrapped_turntable():
    assert joint_travel(np.zeros(3), np.array([0.1, -0.2, 0.3]), 0.0, 0.0) == pytest.approx(0.6)
    # the turntable turns the short way: 350 degrees forward is 10 degrees back
    assert joint_travel(np.zeros(2), np.zeros(2), 0.0, np.radians(350)) == pytest.approx(np.radians(10))


class AzimuthTravel:
    """A fake arm: travel = |delta azimuth| in radians, duration = travel / 2 rad/s."""

    def __init__(self) -> None:
        self.pose: np.ndarray | None = None

    def start(self, pose):
        self.pose = np.asarray(pose, dtype=np.float64).copy()

    def move_to(self, pose):
        d = np.radians(abs(((pose[0] - self.pose[0]) + 180.0) % 360.0 - 180.0))
        self.pose = np.asarray(pose, dtype=np.float64).copy()
        return Travel(float(d), float(d) / 2.0)


def _episode(travel, reward):
    model = AzimuthModel()
    env = RenderEnvironment(model.render, NAMES, PoseSpace(1), motion_sigma=0.0, rng=0, travel=travel)
    filt = ParticleFilter(NAMES, PoseSpace(1), 200, rng=1)
    return run_episode(env, model, filt, RandomPolicy(), Termination(0.999, 4), 0, np.array([30.0]),
                       np.random.default_rng(2), run_to_t_max=True, reward=reward)


def test_the_episode_reports_each_moves_travel_and_the_reward_charges_lambda_per_radian():
    assert isinstance(AzimuthTravel(), TravelModel)
    plain = _episode(None, make_reward("class_certainty"))
    with_arm = _episode(AzimuthTravel(), make_reward("class_certainty"))
    charged = _episode(AzimuthTravel(), make_reward("class_certainty", travel_cost_per_rad=0.5))
    assert all(s.travel_rad is None and s.duration_s is None for s in plain.steps)
    travels = np.array([s.travel_rad for s in with_arm.steps[1:]])
    moves = np.radians(np.abs(with_arm.actions[:, 0]))
    np.testing.assert_allclose(travels, moves, atol=1e-9)  # motion noise 0: the commanded move is executed
    np.testing.assert_allclose([s.duration_s for s in with_arm.steps[1:]], travels / 2)
    assert with_arm.steps[0].travel_rad is None  # the first view has no move
    # same decisions and beliefs; the reward alone changes, by lambda x travel; λ = 0 changes nothing
    np.testing.assert_array_equal(plain.rewards, with_arm.rewards)
    np.testing.assert_allclose(charged.rewards, with_arm.rewards - 0.5 * travels, atol=1e-12)


@pytest.mark.parametrize("name", sorted(REWARDS))
def test_every_reward_takes_the_travel_term(name):
    from avr_nodes.core.types import Belief

    b = Belief(NAMES, np.array([0, 1]), np.array([[0.0], [90.0]]), np.array([0.7, 0.3]), PoseSpace(1))
    r0 = make_reward(name)(b, True, np.array([10.0]), travel_rad=2.0)
    r1 = make_reward(name, travel_cost_per_rad=0.25)(b, True, np.array([10.0]), travel_rad=2.0)
    assert r1 == pytest.approx(r0 - 0.5, abs=1e-6 if name != "entropy_mc" else 1.0)
    assert "travel_cost_per_rad" not in make_reward(name).config()
    with pytest.raises(ValueError, match="travel_cost_per_rad"):
        make_reward(name, travel_cost_per_rad=-1.0)


def test_scenario_travel_keys_are_off_by_default_and_need_an_arm():
    cups = Scenario.load("cups")
    assert cups.arm == "" and cups.travel_cost_per_rad == 0.0
    assert "arm" not in cups.to_params() and "travel_cost_per_rad" not in cups.to_params()
    with pytest.raises(ValueError, match="travel_cost_per_rad"):
        cups.replace(travel_cost_per_rad=0.1)
    on = cups.replace(arm="panda_turntable", travel_cost_per_rad=0.1)
    assert on.to_params()["travel_cost_per_rad"] == 0.1


@pytest.fixture(scope="module")
def panda():
    from avr_nodes.core.arm_config import load_arm_config
    from avr_nodes.core.kinematics import ArmKinematics

    return ArmKinematics(load_arm_config("panda_turntable"))


def test_arm_travel_on_the_shipped_panda_and_turntable(panda):
    arm = ArmTravel(panda, radius=0.4, fixed_elevation_deg=20.0)
    arm.start(np.array([0.0]))
    q0, yaw0 = arm.q.copy(), arm.turntable_rad
    still = arm.move_to(np.array([0.0]))
    assert still.joint_rad < 0.05 and still.duration_s < 0.1
    small = arm.move_to(np.array([10.0]))  # inside the arm's sector: the arm moves, the turntable stays
    assert arm.turntable_rad == pytest.approx(yaw0)
    assert small.joint_rad == pytest.approx(joint_travel(q0, arm.q, yaw0, yaw0))
    assert small.joint_rad > 0.01
    assert small.duration_s == pytest.approx(panda.duration(q0, arm.q, yaw0, yaw0))
    big = arm.move_to(np.array([190.0]))  # far outside: the turntable turns the object
    assert abs(arm.turntable_rad - yaw0) > 1.0 and big.joint_rad >= abs(np.radians(180.0)) - 0.4
    assert big.duration_s > 0


def test_preview_is_the_travel_of_the_move_without_making_it(panda):
    from avr_nodes.core.travel import ExpectedTravel

    arm = ArmTravel(panda, radius=0.4, fixed_elevation_deg=20.0)
    arm.start(np.array([0.0]))
    q, yaw = arm.q.copy(), arm.turntable_rad
    seen = arm.preview(np.array([15.0]))
    np.testing.assert_array_equal(arm.q, q)
    assert arm.turntable_rad == yaw
    assert arm.move_to(np.array([15.0])).joint_rad == pytest.approx(seen.joint_rad)
    expected = ExpectedTravel(ArmTravel(panda, 0.4, 20.0))(np.array([0.0]), np.array([[0.0], [15.0]]))
    assert expected[0] < 0.05 and expected[1] == pytest.approx(seen.joint_rad)


def test_the_figures_cost_scenario_prices_travel_and_plans_ahead():
    from avr_nodes.core.scenario import config_dir

    s = Scenario.load(config_dir() / "figures_cost.yaml")
    figures = Scenario.load("figures")
    assert s.name == "figures_cost" and s.arm == "panda_turntable" and s.travel_cost_per_rad > 0 and s.gamma > 0
    assert s.min_move_deg > 0 == figures.min_move_deg  # a priced policy looks somewhere new (core.policy.kernel_q)
    # N_R: twice the figures' 25 training episodes per class (docs/results/figures_cost/NOTES.md)
    assert s.n_train_episodes == 2 * figures.n_train_episodes
    own = ("arm", "travel_cost_per_rad", "gamma", "min_move_deg", "n_train_episodes")
    same = {k: v for k, v in s.to_params().items() if k not in own}
    assert same == {k: v for k, v in figures.to_params().items() if k not in own}
