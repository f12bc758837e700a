"""Extended KL distance (paper Eq. 24-30): properties of both backends and their agreement."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import spearmanr

from avr_nodes.core.ekl import FaithfulEKL, FastEKL, default_bandwidth, make_ekl, theta
from avr_nodes.core.types import Belief, PoseSpace

CLASSES = ("a", "b", "c", "d")


def cluster_belief(rng: np.random.Generator, space: PoseSpace, m: int = 720, el_band=(25.0, 65.0)) -> Belief:
    n = int(rng.integers(1, 4))
    cls = rng.integers(0, len(CLASSES), size=n)
    mu = rng.uniform(0.0, 360.0, size=n)
    sd = rng.uniform(3.0, 40.0, size=n)
    pick = rng.integers(0, n, size=m)
    az = np.mod(mu[pick] + sd[pick] * rng.normal(size=m), 360.0)
    if space.dims == 1:
        poses = az[:, None]
    else:
        el0 = rng.uniform(el_band[0] + 5, el_band[1] - 5, size=n)
        poses = np.column_stack([az, np.clip(el0[pick] + 3.0 * rng.normal(size=m), *el_band)])
    w = rng.random(m) + 0.5
    return Belief(CLASSES, cls[pick], poses, w / w.sum(), space)


@pytest.fixture(params=[1, 2], ids=["1d", "2d"])
def setup(request):
    space = PoseSpace(request.param)
    bw = default_bandwidth(space, 720, 4) if space.dims == 1 else 4.0
    fast = FastEKL(space, bw, az_step=1.0 if space.dims == 1 else 5.0, el_step=5.0, single_precision=False)
    faithful = FaithfulEKL(space, bw, n_mc=128)
    return space, fast, faithful


def test_identical_states_have_zero_distance_and_others_positive(setup):
    space, fast, faithful = setup
    rng = np.random.default_rng(1)
    a, b = cluster_belief(rng, space), cluster_belief(rng, space)
    assert fast.distance(a, a) == pytest.approx(0.0, abs=1e-9)
    pa = faithful.prepare(a, np.random.default_rng(5))
    assert faithful.distance_prepared(pa, pa) == pytest.approx(0.0, abs=1e-12)
    assert fast.distance(a, b) > 1.0
    assert faithful.distance(a, b, np.random.default_rng(2)) > 1.0


def test_distance_is_symmetric(setup):
    space, fast, faithful = setup
    rng = np.random.default_rng(2)
    a, b = cluster_belief(rng, space), cluster_belief(rng, space)
    assert fast.distance(a, b) == pytest.approx(fast.distance(b, a), rel=1e-9)
    pa, pb = faithful.prepare(a, np.random.default_rng(3)), faithful.prepare(b, np.random.default_rng(4))
    assert faithful.distance_prepared(pa, pb) == pytest.approx(faithful.distance_prepared(pb, pa), rel=1e-12)
    # with independent Monte Carlo samples the estimate is symmetric up to its noise
    d1 = faithful.distance(a, b, np.random.default_rng(7))
    d2 = faithful.distance(b, a, np.random.default_rng(8))
    assert d1 == pytest.approx(d2, rel=0.15)


def test_fast_and_faithful_agree_in_rank(setup):
    space, fast, faithful = setup
    rng = np.random.default_rng(3)
    states = [cluster_belief(rng, space) for _ in range(9)]
    f, g = [], []
    for i in range(len(states)):
        for j in range(i + 1, len(states)):
            f.append(fast.distance(states[i], states[j]))
            g.append(faithful.distance(states[i], states[j], np.random.default_rng(100 * i + j)))
    rho = spearmanr(f, g)[0]
    assert rho >= 0.9, (rho, np.round(f, 2), np.round(g, 2))


def test_shift_property_fast(setup):
    space, fast, _ = setup
    rng = np.random.default_rng(4)
    # 2-D: states and shifts keep the smoothing window inside the band (grid_mass drops mass beyond it)
    s, s2 = cluster_belief(rng, space, el_band=(35.0, 50.0)), cluster_belief(rng, space, el_band=(35.0, 50.0))
    a = np.array([40.0] if space.dims == 1 else [40.0, 5.0])
    a2 = np.array([-75.0] if space.dims == 1 else [-75.0, 10.0])
    lhs = fast.distance(theta(s, a), theta(s2, a2))
    rhs = fast.distance(s, theta(s2, a2 - a))
    assert lhs == pytest.approx(rhs, rel=1e-9)
    # and the profile over all grid shifts gives the same number without moving any particle
    prof = fast.profiles(fast.prepare(s), fast.prepare_base([fast.prepare(s2)]))
    assert fast.interpolate(prof, (a2 - a)[None, :])[0] == pytest.approx(rhs, rel=1e-9)
    assert lhs != pytest.approx(fast.distance(s, s2), rel=1e-3)  # the shift matters


def test_shift_property_faithful_continuous_shifts(setup):
    space, _, faithful = setup
    rng = np.random.default_rng(5)
    s, s2 = cluster_belief(rng, space), cluster_belief(rng, space)
    a = np.array([33.3] if space.dims == 1 else [33.3, 7.7])
    a2 = np.array([-101.7] if space.dims == 1 else [-101.7, -3.1])
    # theta(s, a)'s samples are s's samples moved by a when drawn with the same seed
    lhs = faithful.distance_prepared(faithful.prepare(theta(s, a), np.random.default_rng(1)),
                                     faithful.prepare(theta(s2, a2), np.random.default_rng(2)))
    rhs = faithful.distance_prepared(faithful.prepare(s, np.random.default_rng(1)),
                                     faithful.prepare(theta(s2, a2 - a), np.random.default_rng(2)))
    assert lhs == pytest.approx(rhs, rel=1e-9)
    # the batched shifted distances of the policy path give the same value
    base_state = faithful.prepare(s2, np.random.default_rng(2))
    base = faithful.prepare_base([base_state], [s2])
    batched = faithful.shifted_distances(faithful.prepare(s, np.random.default_rng(1)), base, (a2 - a)[None, :])
    moved = faithful.prepare(theta(s2, a2 - a), np.random.default_rng(2))
    assert batched[0] == pytest.approx(faithful.distance_prepared(faithful.prepare(s, np.random.default_rng(1)), moved),
                                       rel=1e-9)


def test_fast_interpolation_between_grid_shifts_is_between_neighbours():
    space = PoseSpace(1)
    rng = np.random.default_rng(6)
    fast = FastEKL(space, 2.0)
    s, s2 = cluster_belief(rng, space), cluster_belief(rng, space)
    prof = fast.profiles(fast.prepare(s), fast.prepare_base([fast.prepare(s2)]))
    mid = fast.interpolate(prof, np.array([[10.5]]))[0]
    assert min(prof[0, 10], prof[0, 11]) <= mid <= max(prof[0, 10], prof[0, 11])
    assert fast.interpolate(prof, np.array([[-350.0]]))[0] == pytest.approx(prof[0, 10])


def test_bad_parameters_are_named():
    space = PoseSpace(1)
    with pytest.raises(ValueError, match="bandwidth"):
        FastEKL(space, 0.0)
    with pytest.raises(ValueError, match="az_step"):
        FastEKL(space, 1.0, az_step=7.0)
    with pytest.raises(ValueError, match="n_mc"):
        FaithfulEKL(space, 1.0, n_mc=0)
    with pytest.raises(ValueError, match="fast, faithful"):
        make_ekl("exact", space, 1.0)


@pytest.mark.parametrize("bandwidth,step", [(30.0, 1.0), (1.0, 1.0), (5.0, 2.0), (150.0, 1.0), (0.1, 1.0)])
def test_1d_grid_mass_equals_the_wrapped_gaussian_filter(bandwidth, step):
    """The 1-D grid mass smooths with one FFT product: the same as scipy.ndimage's wrap-mode filter (incl. a
    window wider than the circle, 150 x 4 > 360 cells, and one narrower than a cell)."""
    from scipy import ndimage

    from avr_nodes.core.ekl import grid_mass
    from avr_nodes.core.grid import PoseGrid

    space = PoseSpace(1)
    grid = PoseGrid(space, step, centred=False)
    b = cluster_belief(np.random.default_rng(int(bandwidth * 10)), space, m=1440)
    hist = np.zeros((4, grid.n_az))
    np.add.at(hist, (b.classes, *grid.cell_index(b.poses)), b.weights)
    ref = np.maximum(ndimage.gaussian_filter(hist, sigma=[0.0, bandwidth / step], mode=["constant", "wrap"],
                                             truncate=4.0), 0.0)
    ref /= ref.sum()
    got = grid_mass(b, grid, bandwidth)
    assert got.shape == (4, grid.n_az) and got.sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15)


@pytest.mark.parametrize("dims", [1, 2])
def test_prepare_many_equals_prepare_one_at_a_time(dims):
    space = PoseSpace(dims)
    fast = FastEKL(space, 20.0 if dims == 1 else 6.0, az_step=1.0 if dims == 1 else 5.0)
    rng = np.random.default_rng(11)
    beliefs = [cluster_belief(rng, space, m=int(rng.integers(300, 900))) for _ in range(7)]
    many = fast.prepare_many(beliefs)
    assert len(many) == len(beliefs) and fast.prepare_many([]) == []
    for b, st in zip(beliefs, many):
        one = fast.prepare(b)
        for name in ("mass", "log_mass", "spec_mass", "spec_log"):
            np.testing.assert_array_equal(getattr(st, name), getattr(one, name))
        assert st.neg_entropy == one.neg_entropy


@pytest.mark.parametrize("window", [5.0, 30.0])
def test_tabulated_parzen_densities_agree_with_the_exact_sums(window):
    """FaithfulEKL(table_step): the same Monte Carlo samples, the log densities interpolated from a table (a sixteenth
    of the window) instead of summed: within a few 1e-2 above the floor, distances within 1e-3 relative."""
    from avr_nodes.core.experience import ExperienceBase

    space = PoseSpace(1)
    exact, table = FaithfulEKL(space, window, n_mc=128), FaithfulEKL(space, window, n_mc=128, table_step=window / 16)
    rng = np.random.default_rng(11)
    a = cluster_belief(rng, space)
    pe, pt = exact.prepare(a, np.random.default_rng(1)), table.prepare(a, np.random.default_rng(1))
    np.testing.assert_array_equal(pe.sample_poses, pt.sample_poses)  # the same draws
    q, c = rng.uniform(0.0, 360.0, 3000), rng.integers(0, 4, 3000)
    le = exact._log_density(pe.tree, pe.tree_weights, q[:, None], c, 4)
    lt = table._interpolate(pt.table, c, q)
    above = le > exact._log_floor(4) + 1.0
    assert above.sum() > 300 and np.max(np.abs(le - lt)[above]) < 0.05
    assert np.all(lt >= exact._log_floor(4) - 1e-9)  # floored as the sums
    # the distances of moved states against a small base, and between two states
    beliefs = [cluster_belief(rng, space) for _ in range(12)]
    base = ExperienceBase.from_triples(beliefs, rng.uniform(-180, 180, (12, 1)), rng.random(12), np.arange(12),
                                       np.zeros(12, np.int64), {"toy": 3})
    moves = np.array([[-170.0], [-30.0], [0.0], [45.0], [120.0]])
    de = exact.prepare_pairs(base, 0).query(a, np.random.default_rng(2)).at_moves(moves)
    dt = table.prepare_pairs(base, 0).query(a, np.random.default_rng(2)).at_moves(moves)
    big = de > 1.0
    assert big.sum() > 10
    np.testing.assert_allclose(dt[big], de[big], rtol=1e-3)
    b = beliefs[0]
    assert table.distance(a, b) == pytest.approx(exact.distance(a, b), rel=1e-3)


def test_tabulated_parzen_densities_are_1d_and_faithful_only():
    from avr_nodes.core.policy import KernelQConfig

    with pytest.raises(ValueError, match="1-D pose spaces only"):
        FaithfulEKL(PoseSpace(2), 4.0, table_step=0.25)
    with pytest.raises(ValueError, match='parzen_table_step is a setting of ekl="faithful"'):
        KernelQConfig(ekl="fast", parzen_table_step=1.0)
    with pytest.raises(ValueError, match="parzen_table_step must be"):
        KernelQConfig(ekl="faithful", parzen_table_step=-1.0)
    assert make_ekl("faithful", PoseSpace(1), 30.0, parzen_table_step=2.0).table_step == pytest.approx(2.0)
