"""The planning-ahead policy ``lookahead`` (issue 29): reproducible under a seed, it prices motion,
and it values a sequence of two moves where the one-step greedy price cannot.

The synthetic model: two classes that look the same everywhere except in a "telling" window of
azimuths, where the feature is +1 for one class and -1 for the other (a Gaussian likelihood around
it); the pose is known (the belief's particles sit at azimuth 0). A synthetic travel estimate prices
the length of a move, and in the two-move case makes moves over ``REACH`` degrees prohibitive (an
arm that turns at most so far per move): the telling view at 180 degrees is then reachable only
through an uninformative view on the way.
"""

from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.angles import wrap_signed
from avr_nodes.core.likelihood import GibbsLikelihood
from avr_nodes.core.model_build import build_model
from avr_nodes.core.policy import (
    POLICY_NAMES,
    InformationGainCostPolicy,
    LookaheadConfig,
    LookaheadPolicy,
    make_policy,
)
from avr_nodes.core.policy.lookahead import gibbs_pca_log_likelihood_many
from avr_nodes.core.scenario import Scenario
from avr_nodes.core.types import Belief, PoseSpace
from avr_nodes.core.views import MoveSet
from support.synthetic_views import SyntheticRenderer

S1 = PoseSpace(1)
NAMES = ("plain", "marked")
SIGMA = 0.3
REACH = 100.0


class WindowModel:
    """Features (1,): 0 outside the windows, +1 (class 1) / -1 (class 0) inside |azimuth - centre| <
    half."""

    def __init__(self, centres: tuple[float, ...], half: float = 40.0) -> None:
        self.centres, self.half = centres, half

    def expected_features(self, classes: np.ndarray, poses: np.ndarray) -> np.ndarray:
        az = np.asarray(poses, dtype=np.float64)[:, 0]
        inside = np.zeros(az.shape, dtype=bool)
        for c in self.centres:
            inside |= np.abs(wrap_signed(az - c)) < self.half
        sign = np.where(np.asarray(classes) == 1, 1.0, -1.0)
        return (inside * sign)[:, None]

    def log_likelihood(
        self, features: np.ndarray, classes: np.ndarray, poses: np.ndarray
    ) -> np.ndarray:
        return self.log_likelihood_many(np.asarray(features)[None], classes, poses)[0]

    def log_likelihood_many(
        self, features: np.ndarray, classes: np.ndarray, poses: np.ndarray
    ) -> np.ndarray:
        mean = self.expected_features(classes, poses)[:, 0]  # (M,)
        f = np.asarray(features, dtype=np.float64).reshape(-1, 1)  # (S, 1)
        return -0.5 * ((f - mean[None, :]) / SIGMA) ** 2


def known_pose_belief(n: int = 200) -> Belief:
    """Both classes equally likely, the pose known to within a degree (azimuth 0)."""
    rng = np.random.default_rng(0)
    classes = np.repeat(np.arange(2), n // 2)
    poses = np.mod(rng.normal(0.0, 0.5, size=(n, 1)), 360.0)
    return Belief(NAMES, classes, poses, np.full(n, 1.0 / n), S1)


def reach_travel(pose: np.ndarray, moves: np.ndarray) -> np.ndarray:
    """The move's length in rad, plus 50 rad (prohibitive) beyond ``REACH`` degrees."""
    d = np.abs(np.asarray(moves, dtype=np.float64)[:, 0])
    return np.radians(d) + np.where(d > REACH, 50.0, 0.0)


def lopsided_travel(pose: np.ndarray, moves: np.ndarray) -> np.ndarray:
    """Turning left (negative moves) costs three times as much as turning right."""
    m = np.asarray(moves, dtype=np.float64)[:, 0]
    return np.radians(np.abs(m)) * np.where(m < 0, 3.0, 1.0)


def config(**kw: object) -> LookaheadConfig:
    base: dict[str, object] = {
        "simulations": 200,
        "depth": 2,
        "n_support": 64,
        "n_observations": 2,
        "feature_noise": 0.0,
    }
    return LookaheadConfig(**{**base, **kw})  # type: ignore[arg-type]


def test_same_seed_same_decision_and_the_budget_is_the_simulation_count():
    pol = LookaheadPolicy(WindowModel((180.0,)), reach_travel, 0.05, config(simulations=40))
    b = known_pose_belief()
    a1 = pol.select(b, np.random.default_rng(7))
    assert pol.last_simulations == 40
    a2 = pol.select(b, np.random.default_rng(7))
    np.testing.assert_array_equal(a1, a2)
    moves = [float(pol.select(b, np.random.default_rng(s))[0]) for s in range(4)]
    assert len(set(moves)) > 1  # the seed does decide: the moves are drawn, not fixed


def test_two_equally_informative_moves_the_cheaper_one_wins_under_a_price():
    # the windows at +90 and -90 tell the classes apart equally well
    model = WindowModel((90.0, 270.0))
    b = known_pose_belief()
    for seed in range(3):
        a = LookaheadPolicy(model, lopsided_travel, 0.1, config(depth=1)).select(
            b, np.random.default_rng(seed)
        )
        assert 50.0 < a[0] < 130.0, (seed, a)  # the cheap side's window, not the dear one's at -90
    # without the price both windows are worth the same (the root's grid holds +90 and -90)
    blind = LookaheadPolicy(model, None, 0.0, config(depth=1, feature_noise=0.0))
    moves, values, _ = blind.plan(b, np.random.default_rng(0))
    plus, minus = (int(np.argmin(np.abs(moves[:, 0] - m))) for m in (90.0, -90.0))
    assert moves[plus, 0] == 90.0 and moves[minus, 0] == -90.0
    assert values[plus] == pytest.approx(values[minus], abs=1e-9) and values[plus] > 0.5


def test_it_values_a_two_move_path_where_the_greedy_price_stays_put():
    model = WindowModel((180.0,))
    b = known_pose_belief()
    greedy = InformationGainCostPolicy(model, reach_travel, 0.05, n_hypotheses=8, n_support=64)
    cands, gain, travel = greedy.scores(b, np.random.default_rng(0))
    reachable = np.abs(cands[:, 0]) <= REACH
    # one move within reach tells nothing: the same gain for all of them (H(now) of the belief
    # against the resampled support's, a constant near 0)
    assert np.ptp(gain[reachable]) < 1e-12 and np.all(np.abs(gain[reachable]) < 0.01)
    # the telling view in one move is too dear
    assert np.all(gain[~reachable] - 0.05 * travel[~reachable] < 0)
    g = greedy.select(b, np.random.default_rng(0))
    assert abs(g[0]) < 1e-9  # so the greedy price does not move at all
    look = LookaheadPolicy(model, reach_travel, 0.05, config())
    for seed in range(3):
        a = look.select(b, np.random.default_rng(seed))
        # a move on the way: from there the window is within reach
        assert 40.0 <= abs(a[0]) <= REACH, (seed, a)
    one_step = LookaheadPolicy(model, reach_travel, 0.05, config(depth=1))
    _, values, _ = one_step.plan(b, np.random.default_rng(0))
    assert np.all(values <= 1e-12)  # a depth of one sees only what the greedy price sees


def test_moves_stay_in_the_allowed_set_and_deeper_moves_aim_at_the_same_targets():
    allowed = MoveSet(((-100.0, -40.0), (40.0, 100.0)))
    pol = LookaheadPolicy(WindowModel((180.0,)), reach_travel, 0.05, config(simulations=60))
    b = known_pose_belief()
    moves, values, counts = pol.plan(b, np.random.default_rng(1), allowed=allowed)
    assert allowed.contains(moves).all() and counts.sum() == 60 and values.shape == counts.shape
    assert allowed.contains(pol.select(b, np.random.default_rng(1), allowed=allowed)[None, :]).all()
    # the targets +-(40..100) never include the window at 180, however many moves: nothing is worth
    # anything
    assert np.all(values <= 1e-12)


def test_registered_with_its_settings_and_checked():
    assert "lookahead" in POLICY_NAMES
    pol = make_policy("lookahead", observation_model=WindowModel((180.0,)), simulations=12, depth=3)
    assert isinstance(pol, LookaheadPolicy)
    assert pol.config.simulations == 12 and pol.config.depth == 3
    with pytest.raises(ValueError, match="unknown lookahead setting"):
        make_policy("lookahead", observation_model=WindowModel((180.0,)), sims=12)
    with pytest.raises(ValueError, match="no travel estimate"):
        make_policy("lookahead", observation_model=WindowModel((180.0,)), travel_cost_per_rad=0.1)
    with pytest.raises(ValueError, match="simulations must be an integer >= 1"):
        LookaheadConfig(simulations=0)
    s = Scenario(lookahead_simulations=20, lookahead_depth=3, certainty_threshold=0.8)
    assert s.policy_knobs("lookahead") == {"simulations": 20, "depth": 3, "threshold": 0.8}
    assert s.policy_knobs("info_gain") == {}
    # at its default the key is left out: records and cache keys as before
    assert "lookahead_simulations" not in Scenario().to_params()
    with pytest.raises(ValueError, match="lookahead_depth"):
        Scenario(lookahead_depth=0)


def test_the_support_local_gibbs_likelihood_equals_the_models():
    names = ("cup", "duck", "mug")
    render = SyntheticRenderer(names)
    s2 = PoseSpace(2, (10.0, 80.0))
    model = build_model(
        render,
        names,
        s2,
        np.arange(0.0, 360.0, 30.0),
        elevations=np.array([10.0, 45.0, 80.0]),
        n_components=6,
        n_noisy=0,
        rng=0,
        progress=False,
    )
    lik = GibbsLikelihood(model, 0.05)
    rng = np.random.default_rng(4)
    classes = rng.integers(0, 3, size=50)
    poses = np.column_stack([rng.uniform(0, 360, 50), rng.uniform(5, 85, 50)])
    feats = lik.expected_features(classes[:3], poses[:3]) + 0.01 * rng.standard_normal((3, 6))
    np.testing.assert_allclose(
        gibbs_pca_log_likelihood_many(lik, feats, classes, poses),
        lik.log_likelihood_many(feats, classes, poses),
        rtol=1e-9,
        atol=1e-9,
    )
