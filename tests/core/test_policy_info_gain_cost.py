"""The cost-aware greedy baseline info_gain_cost (issue 18): expected information gain minus lambda x expected
travel; lambda 0 is info_gain; a large lambda prefers the cheap move; registered by name."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.fusion import ParticleFilter
from avr_nodes.core.likelihood import GaussianLikelihood
from avr_nodes.core.model_build import build_model
from avr_nodes.core.policy import POLICY_NAMES, InformationGainCostPolicy, InformationGainPolicy, make_policy
from avr_nodes.core.types import PoseSpace
from support.synthetic_views import SyntheticRenderer

NAMES = ("cup", "duck", "mug", "can")
RENDER = SyntheticRenderer(NAMES)
S1 = PoseSpace(1)


@pytest.fixture(scope="module")
def lik():
    return GaussianLikelihood(build_model(RENDER, NAMES, S1, np.arange(0.0, 360.0, 10.0), n_components=8, n_noisy=12,
                                          covariance="diag", noise_sigma=0.02, max_shift=0, rng=0, progress=False))


@pytest.fixture(scope="module")
def belief(lik):
    pf = ParticleFilter(NAMES, S1, 720, motion_sigma=1.0, rng=3)
    f = lik.observe(RENDER(NAMES[1], np.array([40.0])))
    pf.step(None, lambda c, q: lik.log_likelihood(f, c, q))
    return pf.belief


def abs_move_travel(pose, moves):
    """Travel proportional to the move's length (rad of azimuth)."""
    return np.radians(np.abs(np.asarray(moves)[:, 0]))


def test_registered_and_needs_a_travel_estimate(lik):
    assert "info_gain_cost" in POLICY_NAMES
    with pytest.raises(ValueError, match="travel estimate"):
        make_policy("info_gain_cost", observation_model=lik)
    pol = make_policy("info_gain_cost", observation_model=lik, travel=abs_move_travel, travel_cost_per_rad=0.1)
    assert isinstance(pol, InformationGainCostPolicy) and pol.name == "info_gain_cost"


def test_lambda_zero_chooses_as_info_gain(lik, belief):
    for seed in range(3):
        plain = InformationGainPolicy(lik).select(belief, np.random.default_rng(seed))
        free = InformationGainCostPolicy(lik, abs_move_travel, 0.0).select(belief, np.random.default_rng(seed))
        np.testing.assert_array_equal(plain, free)


def test_the_score_is_gain_minus_lambda_travel_and_a_high_price_picks_the_cheapest_move(lik, belief):
    pol = InformationGainCostPolicy(lik, abs_move_travel, 0.3)
    cands, gain, travel = pol.scores(belief, np.random.default_rng(0))
    np.testing.assert_allclose(travel, np.radians(np.abs(cands[:, 0])))
    _, ent = InformationGainPolicy(lik).expected_entropies(belief, np.random.default_rng(0))
    np.testing.assert_allclose(gain, gain[0] + ent[0] - ent)  # H(now) - E[H(next)]: one constant minus the entropy
    a = pol.select(belief, np.random.default_rng(0))
    best = cands[np.argmax(gain - 0.3 * travel)]
    np.testing.assert_allclose(a, best)
    pricey = InformationGainCostPolicy(lik, abs_move_travel, 100.0).select(belief, np.random.default_rng(0))
    assert abs(float(pricey[0])) == pytest.approx(float(np.min(np.abs(cands[:, 0]))))
