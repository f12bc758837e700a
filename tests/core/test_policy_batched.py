"""The decision speed-ups keep the decisions: the batched information-gain look-ahead equals the
one-observation loop, the kernel-Q sub-grid refinement maximises Q-hat at its resolution, and ties of a
flat Q-hat are broken with the policy's rng (seeded) instead of always taking the first grid move."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.experience import ExperienceBase
from avr_nodes.core.fusion import ParticleFilter
from avr_nodes.core.likelihood import GaussianLikelihood, GibbsLikelihood
from avr_nodes.core.model_build import build_model
from avr_nodes.core.policy import InformationGainPolicy, KernelQConfig, KernelQPolicy, pick_best, wrap_move
from avr_nodes.core.types import Belief, PoseSpace
from support.synthetic_views import SyntheticRenderer

NAMES = ("cup", "duck", "mug", "can")
RENDER = SyntheticRenderer(NAMES)
S1 = PoseSpace(1)


@pytest.fixture(scope="module")
def model_1d():
    return build_model(RENDER, NAMES, S1, np.arange(0.0, 360.0, 10.0), n_components=8, n_noisy=12, covariance="diag",
                       noise_sigma=0.02, max_shift=0, rng=0, progress=False)


@pytest.fixture(scope="module")
def model_2d():
    return build_model(RENDER, NAMES, PoseSpace(2), np.arange(0.0, 360.0, 15.0), [10.0, 30.0, 50.0, 70.0, 80.0],
                       n_components=8, n_noisy=12, covariance="diag", noise_sigma=0.02, max_shift=0, rng=0, progress=False)


def _belief_after_views(lik, space, true_class, poses, seed, n_particles):
    pf = ParticleFilter(NAMES, space, n_particles, motion_sigma=1.0, rng=seed)
    prev = None
    for p in poses:
        f = lik.observe(RENDER(NAMES[true_class], p))
        move = None if prev is None else wrap_move(np.asarray(p) - np.asarray(prev))
        pf.step(move, lambda c, q, _f=f: lik.log_likelihood(_f, c, q))
        prev = p
    return pf.belief


@pytest.mark.parametrize("target", ["class", "belief"])
@pytest.mark.parametrize("which", ["gaussian", "gibbs"])
def test_batched_look_ahead_equals_the_loop_1d(model_1d, which, target):
    # tempered: the synthetic classes are so distinct that one untempered predicted view is always certain
    lik = GaussianLikelihood(model_1d, temperature=1e4) if which == "gaussian" else GibbsLikelihood(model_1d, mu=0.5)
    fast = InformationGainPolicy(lik, n_hypotheses=8, n_support=128, target=target)
    slow = InformationGainPolicy(lik, n_hypotheses=8, n_support=128, target=target, batched=False)
    spread = []
    for i, views in enumerate(([], [[40.0]], [[200.0]], [[200.0], [260.0]], [[10.0], [100.0], [190.0]])):
        b = _belief_after_views(lik, S1, i % 4, views, seed=i, n_particles=720)
        ca, ea = fast.expected_entropies(b, np.random.default_rng(i))
        cb, eb = slow.expected_entropies(b, np.random.default_rng(i))
        np.testing.assert_array_equal(ca, cb)
        np.testing.assert_allclose(ea, eb, rtol=1e-9, atol=1e-9)
        spread.append(np.ptp(eb))
        np.testing.assert_array_equal(fast.select(b, np.random.default_rng(7)), slow.select(b, np.random.default_rng(7)))
    assert max(spread) > 1e-3  # the entropies differ between moves somewhere: a real comparison


def test_batched_look_ahead_equals_the_loop_2d(model_2d):
    lik = GaussianLikelihood(model_2d)
    fast = InformationGainPolicy(lik, n_hypotheses=6, n_support=128)
    slow = InformationGainPolicy(lik, n_hypotheses=6, n_support=128, batched=False)
    b = _belief_after_views(lik, PoseSpace(2), 1, [[30.0, 40.0]], seed=3, n_particles=800)
    ca, ea = fast.expected_entropies(b, np.random.default_rng(5))
    cb, eb = slow.expected_entropies(b, np.random.default_rng(5))
    assert ca.shape == (36, 2)
    np.testing.assert_allclose(ea, eb, rtol=1e-9, atol=1e-9)


# ---------------------------------------------------------------------------------- kernel-Q policy
def _cluster_belief(rng, m=720, mu=None):
    mu = rng.uniform(0.0, 360.0) if mu is None else mu
    cls = rng.choice(4, size=m)
    az = np.mod(mu + np.array([0.0, 0.0, 180.0, 180.0])[cls] + rng.uniform(4.0, 15.0) * rng.normal(size=m), 360.0)
    return Belief(NAMES, cls, az[:, None], np.full(m, 1.0 / m), S1), mu


def _base(rng, n_pairs=60, flat=False):
    beliefs, actions, q = [], [], []
    for _ in range(n_pairs):
        b, mu = _cluster_belief(rng)
        a = rng.uniform(-180.0, 180.0)
        off = (mu + a - 90.0 + 180.0) % 360.0 - 180.0
        beliefs.append(b)
        actions.append([a])
        q.append(0.5 if flat else float(np.exp(-0.5 * (off / 20.0) ** 2)))
    return ExperienceBase.from_triples(beliefs, np.array(actions), np.array(q))


@pytest.fixture(scope="module")
def base():
    return _base(np.random.default_rng(0))


def test_subgrid_refinement_maximises_q_hat_at_its_resolution(base):
    pol = KernelQPolicy(base, KernelQConfig(kernel_width=5.0, bandwidth=20.0))
    assert pol.refine == "subgrid"
    nm = KernelQPolicy(base, KernelQConfig(kernel_width=5.0, bandwidth=20.0, refine="nelder-mead"))
    rng = np.random.default_rng(1)
    for i in range(6):
        b, _ = _cluster_belief(rng)
        a = pol.select(b, np.random.default_rng(i))
        qa = pol.q_hat(b, a[None, :])[0]
        grid = pol.q_hat(b, np.arange(-180.0, 180.0, 1.0)[:, None])
        assert qa >= grid.max() - 1e-12  # at least as good as every grid move
        local = pol.q_hat(b, (a[0] + np.arange(-1.0, 1.0001, 0.1))[:, None])
        assert qa >= local.max() - 1e-12  # and the best at 0.1 degree around it
        b_nm = nm.select(b, np.random.default_rng(i))
        q_nm = nm.q_hat(b, b_nm[None, :])[0]
        assert qa >= q_nm - 1e-6 * max(1.0, abs(q_nm))  # no worse than the Nelder-Mead refinement
        assert abs(wrap_move(a - b_nm)[0]) <= 2.0


@pytest.mark.parametrize("single", [False, True])
def test_flat_q_hat_does_not_always_move_zero_and_is_seeded(single):
    flat = _base(np.random.default_rng(2), n_pairs=20, flat=True)  # every stored Q equal: Q-hat is flat
    pol = KernelQPolicy(flat, KernelQConfig(kernel_width=50.0, bandwidth=20.0, single_precision=single))
    b, _ = _cluster_belief(np.random.default_rng(3))
    q = pol.explain(b).q_hat  # the whole action grid, as select sees it
    # a real tie over all 360 grid moves, to the arithmetic's rounding (float32 sums: a few 1e-7; tie tolerance 1e-6)
    assert np.ptp(q) <= (1e-6 if single else 1e-12)
    moves = np.array([pol.select(b, np.random.default_rng(s))[0] for s in range(12)])
    assert np.sum(np.abs(moves) < 1.0) <= 2  # not the first grid candidate (0 degrees) every time
    assert len(np.unique(np.round(moves, 6))) >= 8
    again = np.array([pol.select(b, np.random.default_rng(s))[0] for s in range(12)])
    np.testing.assert_array_equal(moves, again)  # same seed, same move


def test_pick_best_draws_only_on_ties():
    rng = np.random.default_rng(4)
    state = rng.bit_generator.state
    assert pick_best(np.array([0.1, 0.7, 0.3]), rng) == 1
    assert rng.bit_generator.state == state  # no tie: no randomness consumed (decisions as before)
    picks = {pick_best(np.array([0.2, 0.9, 0.9 + 1e-13, 0.1, 0.9]), rng) for _ in range(60)}
    assert picks == {1, 2, 4}
    assert pick_best(np.array([3.0, 1.0, 1.0]), rng, maximise=False) in (1, 2)


def test_refine_option_is_checked(base):
    with pytest.raises(ValueError, match="refine"):
        KernelQPolicy(base, KernelQConfig(refine="simplex"))
    with pytest.raises(ValueError, match="subgrid"):
        KernelQPolicy(base, KernelQConfig(ekl="faithful", refine="subgrid"))
    with pytest.raises(ValueError, match="subgrid_step"):
        KernelQPolicy(base, KernelQConfig(subgrid_step=0.0))


def test_coarser_candidate_grid_and_single_precision_still_maximise_q_hat(base):
    ref = KernelQPolicy(base, KernelQConfig(kernel_width=5.0, bandwidth=20.0))
    for kw in ({"grid_stride": 2}, {"single_precision": True}):
        pol = KernelQPolicy(base, KernelQConfig(kernel_width=5.0, bandwidth=20.0, **kw))
        rng = np.random.default_rng(8)
        for i in range(4):
            b, _ = _cluster_belief(rng)
            a = pol.select(b, np.random.default_rng(i))
            qa = ref.q_hat(b, a[None, :])[0]  # judged by the double-precision, full-grid Q-hat
            grid = ref.q_hat(b, np.arange(-180.0, 180.0, 1.0)[:, None])
            assert qa >= grid.max() - 1e-4 * max(1.0, abs(grid.max())), kw
    with pytest.raises(ValueError, match="grid_stride"):
        KernelQPolicy(base, KernelQConfig(grid_stride=0))
