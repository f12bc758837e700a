"""The learned policy prices its own move (issue 18): the experience base stores each move's travel, the stored
returns are taken without it and the candidate's expected travel is charged at decision time (core.policy.kernel_q,
"The price of motion").

The toy world of test_policy_toy (one informative azimuth, here a wide mark) with a travel model proportional to
the executed azimuth change."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.episode import RenderEnvironment
from avr_nodes.core.experience import ExperienceBase
from avr_nodes.core.fusion import ParticleFilter
from avr_nodes.core.policy import KernelQConfig, KernelQPolicy, make_policy
from avr_nodes.core.rewards import make_reward
from avr_nodes.core.termination import Termination
from avr_nodes.core.training import experience_from_sequences, train_experience
from avr_nodes.core.travel import Travel
from avr_nodes.core.types import Belief, PoseSpace
from support.synthetic_views import MarkToy, wrap180

NAMES = ("A", "B")
SPACE = PoseSpace(1)
WORLD = MarkToy(sigma=0.25, mark_width=40.0)


class AzimuthTravel:
    """A TravelModel: the executed azimuth change, in radians (1 s per radian)."""

    def start(self, pose: np.ndarray) -> None:
        self.az = float(np.asarray(pose).reshape(-1)[0])

    def move_to(self, pose: np.ndarray) -> Travel:
        az = float(np.asarray(pose).reshape(-1)[0])
        rad = abs(float(np.radians(wrap180(az - self.az))))
        self.az = az
        return Travel(rad, rad)


def expected_azimuth_travel(pose: np.ndarray, moves: np.ndarray) -> np.ndarray:
    return np.radians(np.abs(np.asarray(moves, dtype=np.float64)[:, 0]))


def train(lam: float, seed: int = 3) -> ExperienceBase:
    env = RenderEnvironment(WORLD.render, NAMES, SPACE, motion_sigma=1.0, rng=1, travel=AzimuthTravel())
    return train_experience(env, WORLD, ParticleFilter(NAMES, SPACE, 360, motion_sigma=1.0, rng=2),
                            make_reward("class_certainty", travel_cost_per_rad=lam), Termination(0.9, 3),
                            n_episodes_per_class=20, gamma=0.0, rng=np.random.default_rng(seed), config={"toy": 1},
                            progress=False)


@pytest.fixture(scope="module")
def bases() -> dict[float, ExperienceBase]:
    return {lam: train(lam) for lam in (0.0, 0.3)}


def first_view(pose: float, seed: int = 0):
    pf = ParticleFilter(NAMES, SPACE, 360, motion_sigma=1.0, rng=seed)
    f = WORLD.observe(WORLD.render("A", [pose]))
    pf.step(None, lambda c, p: WORLD.log_likelihood(f, c, p))
    return pf.belief


def test_the_base_stores_each_moves_travel_and_the_price_is_the_only_difference(bases, tmp_path):
    free, priced = bases[0.0], bases[0.3]
    assert priced.travel is not None and priced.travel.shape == (priced.size,)
    # the executed move (motion noise of 1 degree) of each stored pair, in radians
    np.testing.assert_allclose(priced.travel, np.radians(np.abs(priced.actions[:, 0])), atol=np.radians(5.0))
    # gamma 0: R_t = r_{t+1}; the same random draws, so the returns differ by exactly the move's price
    np.testing.assert_allclose(priced.q + 0.3 * priced.travel, free.q, atol=1e-12)
    # the file keeps it
    back = ExperienceBase.load(priced.save(tmp_path / "b.npz"))
    assert back.travel is not None
    np.testing.assert_allclose(back.travel, priced.travel)


def test_travel_arrays_are_checked():
    b = train(0.3)
    with pytest.raises(ValueError, match="travel values must be finite and >= 0"):
        ExperienceBase(b.class_names, b.space, b.classes, b.poses, b.weights, b.actions, b.q, b.episode, b.step,
                       b.config, -b.travel)
    ep = (0, [b.belief(0), b.belief(1)], [b.actions[0], b.actions[1]], [1.0, 1.0])
    with pytest.raises(ValueError, match="1 travel values for 2 moves"):
        experience_from_sequences([ep], 0.0, travel=[[0.5]])


def test_a_priced_policy_needs_a_travel_estimate_and_a_base_with_travel(bases):
    with pytest.raises(ValueError, match="needs a travel estimate"):
        KernelQPolicy(bases[0.3], KernelQConfig(kernel_width=2.0), None, 0.3)
    no_travel = train_without_arm()
    with pytest.raises(ValueError, match="does not record its moves' travel.*retrain"):
        KernelQPolicy(no_travel, KernelQConfig(kernel_width=2.0), expected_azimuth_travel, 0.3)
    # lambda 0 with a travel estimate: the paper's policy, the same decisions
    plain = KernelQPolicy(no_travel, KernelQConfig(kernel_width=2.0))
    same = make_policy("rl", experience=no_travel, travel=expected_azimuth_travel, travel_cost_per_rad=0.0,
                       kernel_width=2.0)
    for pose in (0.0, 90.0, 250.0):
        b = first_view(pose)
        np.testing.assert_array_equal(plain.select(b, np.random.default_rng(1)), same.select(b, np.random.default_rng(1)))


def train_without_arm() -> ExperienceBase:
    env = RenderEnvironment(WORLD.render, NAMES, SPACE, motion_sigma=1.0, rng=1)
    return train_experience(env, WORLD, ParticleFilter(NAMES, SPACE, 360, motion_sigma=1.0, rng=2),
                            make_reward("class_certainty"), Termination(0.9, 3), n_episodes_per_class=20, gamma=0.0,
                            rng=np.random.default_rng(3), config={"toy": 1}, progress=False)


def test_the_choice_is_the_best_q_hat_net_of_the_price_over_every_candidate(bases):
    """The pruned evaluation (the price only where a candidate can still win) picks what the full one picks."""
    pol = KernelQPolicy(bases[0.3], KernelQConfig(kernel_width=2.0, refine="subgrid"), expected_azimuth_travel, 0.3)
    for pose in (10.0, 100.0, 200.0, 300.0):
        b = first_view(pose)
        d = pol.explain(b)  # Q-hat of the stored returns without their own price, on the whole grid
        net = d.q_hat - 0.3 * expected_azimuth_travel(None, d.moves)
        best = float(net.max())
        a = pol.select(b, np.random.default_rng(0))
        chosen = float(pol.q_hat(b, a[None, :])[0] - 0.3 * np.radians(abs(float(a[0]))))
        assert chosen >= best - 1e-6  # the sub-grid refinement may only improve on the grid's best


def test_the_price_shortens_the_moves_to_the_near_side_of_the_mark():
    """Cost-blind, the policy goes to the middle of the wide mark; priced, it stops on the near side of it, where the
    mark is still well in view (a Gaussian of 40 degrees: at 60 degrees off, a third of its peak)."""
    free = KernelQPolicy(train(0.0), KernelQConfig(kernel_width=2.0))
    priced = KernelQPolicy(train(0.1), KernelQConfig(kernel_width=2.0), expected_azimuth_travel, 0.1)
    starts = np.arange(20.0, 350.0, 25.0)
    starts = starts[np.abs(wrap180(starts - 180.0)) > 60.0]  # the mark not yet in view
    moves, offsets = {}, {}
    for name, pol in (("free", free), ("priced", priced)):
        moves[name] = np.array([float(pol.select(first_view(p), np.random.default_rng(0))[0]) for p in starts])
        offsets[name] = wrap180(starts + moves[name] - 180.0)  # where the camera ends, from the mark's centre
    assert np.max(np.abs(offsets["free"])) <= 15.0, offsets
    assert np.mean(np.abs(moves["priced"])) < np.mean(np.abs(moves["free"])) - 20.0, moves
    near_side = np.sign(offsets["priced"]) == np.sign(wrap180(starts - 180.0))
    assert near_side.all() and np.max(np.abs(offsets["priced"])) <= 60.0, offsets


def test_a_minimum_move_keeps_a_priced_policy_from_staying(bases):
    """With a high price the shortest move is the best; min_move_deg leaves out the moves shorter than it."""
    free = KernelQPolicy(bases[0.3], KernelQConfig(kernel_width=2.0), expected_azimuth_travel, 100.0)
    assert min(abs(float(free.select(first_view(p), np.random.default_rng(0))[0])) for p in (10.0, 100.0, 250.0)) < 20
    for floor in (20.0, 60.0):
        pol = KernelQPolicy(bases[0.3], KernelQConfig(kernel_width=2.0, min_move_deg=floor), expected_azimuth_travel,
                            100.0)
        for pose in (10.0, 100.0, 250.0):
            a = abs(float(pol.select(first_view(pose), np.random.default_rng(0))[0]))
            assert a >= floor - 1e-9, (floor, pose, a)
    with pytest.raises(ValueError, match="min_move_deg"):
        KernelQConfig(min_move_deg=-1.0)


def peaked(pose: float, m: int = 360) -> Belief:
    """Both classes alike, the pose within a few degrees of ``pose``."""
    rng = np.random.default_rng(int(pose) % 360)
    return Belief(NAMES, np.arange(m) % 2, (pose + 3.0 * rng.normal(size=m))[:, None] % 360.0, np.full(m, 1.0 / m), SPACE)


def one_moved_state_two_moves() -> ExperienceBase:
    """Two stored pairs whose moved states are the same (peaked at 10 degrees): a short move (10 degrees, Q 0) and a
    long one (180 degrees, Q 1). Eq. 22 cannot tell them apart; a kernel over the move can."""
    episodes = [(0, [peaked(0.0)], [np.array([10.0])], [0.0]), (1, [peaked(190.0)], [np.array([180.0])], [1.0])]
    return experience_from_sequences(episodes, 0.0, config={"toy": 2})


def test_a_kernel_over_the_move_takes_a_moves_value_from_moves_like_it():
    base = one_moved_state_two_moves()
    s = peaked(0.0)
    eq22 = KernelQPolicy(base, KernelQConfig(kernel_width=10.0))
    moved = KernelQPolicy(base, KernelQConfig(kernel_width=10.0, action_width_deg=30.0))
    wide = KernelQPolicy(base, KernelQConfig(kernel_width=10.0, action_width_deg=1e6))
    a = np.array([[10.0]])
    assert eq22.q_hat(s, a)[0] == pytest.approx(0.5, abs=0.05)  # both pairs' moved states are like theta(s, 10)
    assert moved.q_hat(s, a)[0] == pytest.approx(0.0, abs=1e-6)  # only the short stored move is like a 10-degree one
    np.testing.assert_allclose(wide.q_hat(s, a), eq22.q_hat(s, a), atol=1e-9)  # a very wide kernel: Eq. 22
    # the grid (in place, single precision) and the candidate path compute the same Q-hat with the kernel
    d = moved.explain(s)
    np.testing.assert_allclose(d.q_hat, moved.q_hat(s, d.moves), atol=1e-5)
    assert np.isclose(d.q_hat[np.argmin(np.abs(d.moves[:, 0] - 10.0))], 0.0, atol=1e-5)
    with pytest.raises(ValueError, match="action_width_deg"):
        KernelQConfig(action_width_deg=-1.0)
