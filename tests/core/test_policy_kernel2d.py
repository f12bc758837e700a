"""Kernel-Q policy in 2-D (azimuth x elevation): exact Q at stored pairs, bounded moves, both backends."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.experience import ExperienceBase
from avr_nodes.core.policy import KernelQConfig, KernelQPolicy, action_bounds
from avr_nodes.core.types import Belief, PoseSpace

SPACE = PoseSpace(2, (10.0, 80.0))
NAMES = ("a", "b", "c")


def state(rng, m=300):
    mu_az, mu_el = rng.uniform(0, 360), rng.uniform(25, 65)
    share = rng.dirichlet(np.full(3, 2.0))
    cls = rng.choice(3, size=m, p=share)
    poses = SPACE.wrap(np.column_stack([mu_az + 8 * rng.normal(size=m), mu_el + 4 * rng.normal(size=m)]))
    return Belief(NAMES, cls, poses, np.full(m, 1.0 / m), SPACE), mu_az, mu_el


@pytest.fixture(scope="module")
def base():
    rng = np.random.default_rng(0)
    beliefs, acts, q = [], [], []
    for _ in range(24):
        b, mu_az, mu_el = state(rng)
        a = np.array([rng.uniform(-180, 180), rng.uniform(10 - mu_el, 80 - mu_el)])
        beliefs.append(b)
        acts.append(a)
        # good moves end near (azimuth 90, elevation 60)
        off = ((mu_az + a[0] - 90 + 180) % 360 - 180, mu_el + a[1] - 60)
        q.append(float(np.exp(-0.5 * (off[0] ** 2 + off[1] ** 2) / 20.0**2)))
    return ExperienceBase.from_triples(beliefs, np.array(acts), np.array(q))


@pytest.mark.parametrize("ekl", ["fast", "faithful"])
def test_q_hat_is_the_stored_q_at_a_stored_pair(base, ekl):
    policy = KernelQPolicy(base, KernelQConfig(kernel_width=1e-3, ekl=ekl, bandwidth=4.0))
    for i in (0, 5, 17):
        q = policy.q_hat(base.belief(i), base.actions[i][None, :], np.random.default_rng(i))
        assert q[0] == pytest.approx(base.q[i], abs=1e-9)


@pytest.mark.parametrize("ekl", ["fast", "faithful"])
def test_moves_stay_in_the_band_and_maximise_q_hat(base, ekl):
    policy = KernelQPolicy(base, KernelQConfig(kernel_width=8.0, ekl=ekl, bandwidth=4.0, search_candidates=12))
    rng = np.random.default_rng(7)
    for _ in range(2):
        b, mu_az, mu_el = state(rng)
        lo, hi = action_bounds(b)
        a = policy.select(b, np.random.default_rng(1))
        assert -180 < a[0] <= 180 and lo[1] - 1e-9 <= a[1] <= hi[1] + 1e-9
        np.testing.assert_array_equal(a, policy.select(b, np.random.default_rng(1)))
        # Q-hat at the chosen move is at least that of every grid move (the optimiser found the top)
        grid = np.array([[az, el] for az in np.arange(-175, 181, 15.0) for el in np.linspace(lo[1], hi[1], 5)])
        q_grid = policy.q_hat(b, grid, np.random.default_rng(1))
        assert policy.q_hat(b, a[None, :], np.random.default_rng(1))[0] >= q_grid.max() - 0.02
