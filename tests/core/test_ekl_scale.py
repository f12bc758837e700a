"""The scale of the state distance (issue 17): the floor's cap, fast against faithful by ratio (not only by
rank), the same in 1-D and 2-D, and the normalisation of D."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.ekl import FaithfulEKL, FastEKL
from avr_nodes.core.experience import ExperienceBase
from avr_nodes.core.policy import KernelQConfig, KernelQPolicy
from avr_nodes.core.types import Belief, PoseSpace

CLASSES = ("a", "b", "c", "d")
M = 1440


def peaks(space: PoseSpace, masses: dict[int, float], az: float, el: float = 40.0, sd: float = 3.0,
          seed: int = 0) -> Belief:
    """A belief of ``M`` particles: per class ``k`` a Gaussian pose peak (``sd`` degrees) at (az, el) holding
    ``masses[k]`` of the particles, as the cups' beliefs after a view."""
    rng = np.random.default_rng(seed)
    counts = {k: int(round(M * m)) for k, m in masses.items()}
    cls = np.concatenate([np.full(n, k) for k, n in counts.items()])
    a = np.mod(az + sd * rng.normal(size=cls.size), 360.0)
    poses = a[:, None] if space.dims == 1 else np.column_stack([a, np.clip(el + sd * rng.normal(size=cls.size), 10, 80)])
    return Belief(CLASSES, cls, poses, np.full(cls.size, 1.0 / cls.size), space)


@pytest.mark.parametrize("dims", [1, 2])
def test_the_constant_floor_caps_the_distance_of_far_apart_states(dims: int) -> None:
    """The diagnosis of issue 17: with the density floor (1e-4 of the uniform density) every pose offset beyond
    a few windows costs the same, about 2 log(peak / floor) -- the EKL cannot rank far states."""
    space = PoseSpace(dims)
    ekl = FastEKL(space, 5.0, az_step=1.0 if dims == 1 else 5.0, single_precision=False)
    ref = peaks(space, {0: 0.5, 1: 0.5}, 100.0)
    capped = [ekl.distance(ref, peaks(space, {0: 0.5, 1: 0.5}, 100.0 + o, seed=1)) for o in (60.0, 120.0, 170.0)]
    assert max(capped) - min(capped) < 0.05 * max(capped) and max(capped) < 40.0


def _pairs(space: PoseSpace) -> list[tuple[Belief, Belief]]:
    a = {0: 0.5, 1: 0.5}
    return [
        (peaks(space, a, 100.0), peaks(space, a, 100.0, seed=1)),  # the same state, other draws
        (peaks(space, a, 100.0), peaks(space, a, 104.0, seed=1)),
        (peaks(space, a, 100.0), peaks(space, a, 112.0, seed=1)),
        (peaks(space, a, 100.0), peaks(space, a, 130.0, seed=1)),
        (peaks(space, a, 100.0, sd=2.0), peaks(space, a, 110.0, sd=6.0, seed=1)),
        (peaks(space, a, 100.0), peaks(space, {0: 0.9, 1: 0.1}, 100.0, seed=1)),
        (peaks(space, a, 100.0), peaks(space, {0: 1.0}, 106.0, seed=1)),
        (peaks(space, {0: 1.0}, 20.0), peaks(space, {0: 1.0}, 50.0, seed=1)),
        (peaks(space, {0: 0.45, 1: 0.45, 2: 0.1}, 200.0), peaks(space, {0: 0.5, 1: 0.5}, 205.0, seed=1)),
    ]


@pytest.mark.parametrize("dims", [1, 2])
@pytest.mark.parametrize("window", [5.0, 30.0])
def test_fast_and_faithful_agree_by_ratio(dims: int, window: float) -> None:
    """Eq. 29 on gridded densities (fast) against Parzen + Monte Carlo (Eq. 30, faithful), same window and
    floor: every ratio within [0.8, 1.25] for distances above 1 (both below 1 together for near-identical
    states), over states from identical to far apart in pose and class, in 1-D and 2-D."""
    space = PoseSpace(dims)
    step = 1.0 if dims == 1 else 2.0
    fast = FastEKL(space, window, az_step=step, el_step=2.0, single_precision=False)
    faithful = FaithfulEKL(space, window, n_mc=1024)
    for a, b in _pairs(space):
        df = fast.distance(a, b)
        dm = faithful.distance(a, b, np.random.default_rng(3))
        if max(df, dm) < 1.0:
            assert min(df, dm) < 1.0, (dims, window, df, dm)
            continue
        assert 0.8 <= df / dm <= 1.25, (dims, window, df, dm)


def test_the_distance_scale_is_the_kernel_width_divided_by_it() -> None:
    """``distance_scale`` c normalises the EKL before Eq. 31: the policy with (D, c) has the Q-hat of (D / c, 1)."""
    space = PoseSpace(1)
    beliefs = [peaks(space, {0: 0.5, 1: 0.5}, az, seed=i) for i, az in enumerate((10.0, 80.0, 200.0, 300.0))]
    beliefs += [peaks(space, {0: 1.0}, az, seed=9 + i) for i, az in enumerate((40.0, 250.0))]
    base = ExperienceBase.from_triples(beliefs, np.array([[30.0], [-60.0], [150.0], [0.0], [90.0], [-120.0]]),
                                       np.array([-0.7, -1.0, -1.4, -0.9, -0.6, -1.2]))
    query = peaks(space, {0: 0.5, 1: 0.5}, 120.0, seed=20)
    moves = np.arange(-180.0, 180.0, 15.0)[:, None]
    scaled = KernelQPolicy(base, KernelQConfig(kernel_width=50.0, distance_scale=10.0, single_precision=False))
    plain = KernelQPolicy(base, KernelQConfig(kernel_width=5.0, single_precision=False))
    np.testing.assert_allclose(scaled.q_hat(query, moves), plain.q_hat(query, moves), rtol=1e-12)
    assert not np.allclose(KernelQPolicy(base, KernelQConfig(kernel_width=50.0)).q_hat(query, moves),
                           plain.q_hat(query, moves))
    with pytest.raises(ValueError, match="distance_scale"):
        KernelQConfig(distance_scale=0.0)
