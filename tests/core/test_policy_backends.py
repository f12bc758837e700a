"""The EKL backends behind one interface, the kernel-Q policy's public diagnostics, its config, the angle
helpers and the one pose estimate."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.angles import circular_mean, wrap_azimuth, wrap_move, wrap_signed
from avr_nodes.core.ekl import EKLBackend, PairDistances, StoredPairs, make_ekl
from avr_nodes.core.experience import ExperienceBase
from avr_nodes.core.fusion import pose_estimates
from avr_nodes.core.policy import KernelQConfig, KernelQPolicy, action_bounds, make_policy
from avr_nodes.core.types import Belief, PoseSpace

S1 = PoseSpace(1)
NAMES = ("a", "b", "c")


def cluster(rng, m=240):
    mu = rng.uniform(0.0, 360.0)
    cls = rng.choice(3, size=m)
    az = np.mod(mu + 60.0 * cls + 6.0 * rng.normal(size=m), 360.0)
    return Belief(NAMES, cls, az[:, None], np.full(m, 1.0 / m), S1), mu


@pytest.fixture(scope="module")
def base():
    rng = np.random.default_rng(0)
    beliefs, acts, q = [], [], []
    for _ in range(12):
        b, mu = cluster(rng)
        a = rng.uniform(-180.0, 180.0)
        beliefs.append(b)
        acts.append([a])
        q.append(float(np.exp(-0.5 * (((mu + a - 90.0 + 180.0) % 360.0 - 180.0) / 20.0) ** 2)))
    return ExperienceBase.from_triples(beliefs, np.array(acts), np.array(q))


@pytest.mark.parametrize("name", ["fast", "faithful"])
def test_both_backends_implement_the_one_interface(base, name):
    backend = make_ekl(name, S1, 10.0, az_step=5.0)
    assert isinstance(backend, EKLBackend) and backend.name == name
    pairs = backend.prepare_pairs(base, 0)
    assert isinstance(pairs, StoredPairs) and pairs.size == base.size
    assert backend.prepare_pairs(base, 0) is pairs  # cached in the experience base
    query = pairs.query(cluster(np.random.default_rng(5))[0], np.random.default_rng(1))
    assert isinstance(query, PairDistances)
    lo, hi = np.array([-180.0]), np.array([180.0])
    moves, dist = query.on_grid(lo, hi, 1)
    assert moves.shape == (72, 1) and dist.shape == (72, base.size)
    assert moves.min() > -180.0 and moves.max() == 180.0
    # the grid's distances are the distances at its moves (fast: the profile read at whole cells)
    np.testing.assert_allclose(dist, query.at_moves(moves), rtol=1e-6, atol=1e-9)
    # zero shift: d(s, s_k) for every stored state
    assert query.at_shifts(np.zeros((base.size, 1))).shape == (base.size,)


@pytest.mark.parametrize("ekl", ["fast", "faithful"])
def test_explain_gives_what_the_decision_is_made_of(base, ekl):
    policy = KernelQPolicy(base, KernelQConfig(kernel_width=5.0, ekl=ekl, bandwidth=10.0))
    b = cluster(np.random.default_rng(9))[0]
    moves = np.array([[-90.0], [0.0], [45.0]])
    d = policy.explain(b, moves, np.random.default_rng(2))
    np.testing.assert_array_equal(d.q_hat, policy.q_hat(b, moves, np.random.default_rng(2)))
    assert d.distances.shape == d.weights.shape == (3, base.size)
    np.testing.assert_allclose(d.weights, np.exp(-(d.distances / 5.0) ** 2))
    np.testing.assert_allclose(d.max_weight, d.weights.max(axis=1))
    grid = policy.explain(b)
    assert grid.moves.shape[1] == 1 and np.isfinite(grid.q_hat).all()
    np.testing.assert_allclose(grid.weights, np.exp(-(grid.distances / 5.0) ** 2), rtol=1e-5)


def test_the_faithful_backend_can_search_the_action_grid(base):
    policy = KernelQPolicy(base, KernelQConfig(kernel_width=5.0, ekl="faithful", bandwidth=10.0, search="grid",
                                               az_step=10.0))
    assert policy.search == "grid" and policy.refine == "nelder-mead"
    b = cluster(np.random.default_rng(4))[0]
    lo, hi = action_bounds(b)
    a = policy.select(b, np.random.default_rng(0))
    assert lo[0] < a[0] <= hi[0]
    np.testing.assert_array_equal(a, policy.select(b, np.random.default_rng(0)))


def test_the_config_is_the_one_place_of_the_knobs_and_their_defaults(base):
    assert KernelQConfig().prior_weight == 0.0
    with pytest.raises(TypeError, match="unknown kernel-Q policy setting.*kernel_wdth"):
        make_policy("rl", experience=base, kernel_wdth=3.0)
    with pytest.raises(ValueError, match="search"):
        KernelQConfig(search="annealing")
    pol = make_policy("rl", experience=base, kernel_width=3.0, prior_weight=0.01)
    assert isinstance(pol, KernelQPolicy) and pol.config.kernel_width == 3.0 and pol.prior_weight == 0.01


def test_angle_wraps():
    assert wrap_azimuth(np.array([-1e-20]))[0] == 360.0  # np.mod's rounding, kept
    assert wrap_azimuth(np.array([-1e-20]), strict=True)[0] == 0.0
    np.testing.assert_array_equal(wrap_signed(np.array([180.0, -180.0, 190.0])), [180.0, 180.0, -170.0])
    np.testing.assert_array_equal(wrap_signed(np.array([180.0, -180.0]), lower_closed=True), [-180.0, -180.0])
    np.testing.assert_array_equal(wrap_move(np.array([[350.0, 5.0]])), [[-10.0, 5.0]])
    assert circular_mean(np.sin(np.deg2rad(-30.0)), np.cos(np.deg2rad(-30.0))) == pytest.approx(330.0)
    np.testing.assert_array_equal(S1.difference(np.array([10.0]), np.array([350.0])), [20.0])


def test_the_pose_estimate_of_one_class_and_of_all():
    b = cluster(np.random.default_rng(3))[0]
    every = pose_estimates(b)
    for c in range(3):
        np.testing.assert_allclose(pose_estimates(b, c), every[c], rtol=1e-12, atol=1e-9)
    b.weights[b.classes == 1] = 0.0
    assert np.isnan(pose_estimates(b, 1)).all() and np.isfinite(pose_estimates(b)[1]).all()
