"""Parzen density (Eq. 17), its bandwidth by the mean minimal distance, and the gridded density."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.density import MIN_BANDWIDTH_DEG, ParzenDensity, PoseGrid, grid_density, parzen_bandwidth
from avr_nodes.core.types import Belief, PoseSpace

NAMES = ("a", "b", "c", "d")


def uniform_1d(step: float = 1.0, k: int = 4) -> Belief:
    az = np.arange(0.0, 360.0, step)
    classes = np.repeat(np.arange(k), az.size)
    poses = np.tile(az, k)[:, None]
    return Belief(NAMES[:k], classes, poses, np.full(classes.size, 1.0 / classes.size), PoseSpace(1))


def random_2d(rng: np.random.Generator, m: int = 2000) -> Belief:
    space = PoseSpace(2)
    classes = rng.integers(0, 4, m)
    poses = np.column_stack([rng.uniform(0, 360, m), rng.uniform(10, 80, m)])
    w = rng.uniform(0.1, 1.0, m)
    return Belief(NAMES, classes, poses, w / w.sum(), space)


def test_bandwidth_of_uniform_grid_is_the_spacing():
    assert parzen_bandwidth(uniform_1d(1.0)) == pytest.approx([1.0])
    assert parzen_bandwidth(uniform_1d(4.0)) == pytest.approx([4.0])


def test_bandwidth_is_circular_in_azimuth():
    b = Belief(("a",), [0, 0], [[0.5], [359.5]], [0.5, 0.5], PoseSpace(1))
    assert parzen_bandwidth(b) == pytest.approx([1.0])  # across 0/360, not 359


def test_bandwidth_ignores_duplicates_and_other_classes():
    # a resampled set: every pose three times; plus class 1 at the same poses must not count as neighbours
    az = np.repeat(np.arange(0.0, 360.0, 2.0), 3)
    b = Belief(("a", "b"), np.zeros(az.size, int), az[:, None], np.full(az.size, 1 / az.size), PoseSpace(1))
    assert parzen_bandwidth(b) == pytest.approx([2.0])
    b2 = Belief(("a", "b"), [0, 1], [[10.0], [10.5]], [0.5, 0.5], PoseSpace(1))
    assert parzen_bandwidth(b2) == pytest.approx([MIN_BANDWIDTH_DEG])
    # particles of weight 0 are not part of the density
    b3 = Belief(("a",), [0, 0, 0], [[10.0], [20.0], [10.5]], [0.5, 0.5, 0.0], PoseSpace(1))
    assert parzen_bandwidth(b3) == pytest.approx([10.0])


def test_bandwidth_floor_for_collapsed_belief():
    b = Belief(("a",), np.zeros(100, int), np.full((100, 2), [30.0, 40.0]), np.full(100, 0.01), PoseSpace(2))
    assert parzen_bandwidth(b) == pytest.approx([MIN_BANDWIDTH_DEG] * 2)


def test_bandwidth_2d_grid():
    az, el = np.meshgrid(np.arange(0.0, 360.0, 3.0), np.arange(12.5, 80.0, 5.0), indexing="ij")
    poses = np.column_stack([az.ravel(), el.ravel()])
    b = Belief(("a",), np.zeros(len(poses), int), poses, np.full(len(poses), 1 / len(poses)), PoseSpace(2))
    assert parzen_bandwidth(b) == pytest.approx([3.0, 3.0])


@pytest.mark.parametrize("dims", [1, 2])
def test_parzen_density_integrates_to_one(dims):
    rng = np.random.default_rng(1)
    if dims == 1:
        b = Belief(NAMES, [0, 0, 1, 3], [[1.0], [359.0], [180.0], [90.0]], [0.4, 0.1, 0.3, 0.2], PoseSpace(1))
        dens = ParzenDensity(b, bandwidth=7.0)
    else:
        b = random_2d(rng, 50)
        b.poses[:5, 1] = 10.5  # near the lower band edge: the reflected window keeps the mass inside
        dens = ParzenDensity(b, bandwidth=[6.0, 4.0])
    grid = PoseGrid(b.space, 0.5, 0.25 if dims == 2 else None)
    pts = grid.centres().reshape(-1, dims)
    total = 0.0
    per_class = []
    for k in range(4):
        p = dens.pdf(np.full(len(pts), k), pts).sum() * grid.cell_volume
        per_class.append(p)
        total += p
    assert total == pytest.approx(1.0, abs=2e-3)
    assert per_class == pytest.approx(b.class_probabilities(), abs=2e-3)


def test_logpdf_matches_single_gaussian_and_wraps():
    b = Belief(("a", "b"), [0], [[2.0]], [1.0], PoseSpace(1))
    dens = ParzenDensity(b, bandwidth=3.0)
    q = np.array([[2.0], [358.0], [8.0]])
    expected = -0.5 * (np.array([0.0, 4.0, 6.0]) / 3.0) ** 2 - np.log(3.0 * np.sqrt(2 * np.pi))
    assert dens.logpdf([0, 0, 0], q) == pytest.approx(expected, abs=1e-9)
    assert dens.logpdf([1], [[2.0]])[0] == -np.inf  # no particle of class b
    # far from the particle: very small but finite in log space (no underflow to -inf)
    assert np.isfinite(dens.logpdf([0], [[182.0]])[0])


def test_sample_follows_the_density_and_is_reproducible():
    b = Belief(NAMES, [0, 1, 2, 3], [[0.0, 11.0], [90.0, 45.0], [180.0, 79.0], [270.0, 45.0]],
               [0.1, 0.2, 0.3, 0.4], PoseSpace(2))
    dens = ParzenDensity(b, bandwidth=[5.0, 5.0])
    c1, p1 = dens.sample(20000, np.random.default_rng(7))
    c2, p2 = dens.sample(20000, np.random.default_rng(7))
    assert np.array_equal(c1, c2) and np.array_equal(p1, p2)
    assert np.bincount(c1, minlength=4) / 20000 == pytest.approx([0.1, 0.2, 0.3, 0.4], abs=0.015)
    assert np.all((p1[:, 0] >= 0) & (p1[:, 0] < 360) & (p1[:, 1] >= 10) & (p1[:, 1] <= 80))
    # class 1 samples: mean at the particle, spread = bandwidth
    s = p1[c1 == 1]
    assert s.mean(axis=0) == pytest.approx([90.0, 45.0], abs=0.3)
    assert s.std(axis=0) == pytest.approx([5.0, 5.0], rel=0.05)
    # Monte Carlo entropy of one isotropic Gaussian component: log(2 pi e sigma^2)
    lp = dens.logpdf(np.ones(len(s), int), s)
    h_cond = -np.mean(lp) + np.log(0.2)
    assert h_cond == pytest.approx(np.log(2 * np.pi * np.e * 25.0), abs=0.05)


def test_pose_grid_shape_and_index():
    g1 = PoseGrid(PoseSpace(1), 2.0)
    assert g1.shape == (180,) and g1.cell_volume == 2.0
    assert g1.index(np.array([[0.9], [359.1], [-0.5], [3.1]])).tolist() == [0, 0, 0, 2]
    g2 = PoseGrid(PoseSpace(2), 5.0, 7.0)
    assert g2.shape == (72, 10) and g2.cell_volume == 35.0
    assert g2.centres().shape == (72, 10, 2)
    assert g2.centres()[0, 0].tolist() == [0.0, 13.5]
    idx = g2.index(np.array([[5.0, 10.0], [5.0, 80.0]]))
    assert idx.tolist() == [1 * 10 + 0, 1 * 10 + 9]
    with pytest.raises(ValueError, match="divide 360"):
        PoseGrid(PoseSpace(1), 7.0)
    with pytest.raises(ValueError, match="band width"):
        PoseGrid(PoseSpace(2), 1.0, 3.0)


@pytest.mark.parametrize("dims", [1, 2])
def test_grid_density_matches_parzen(dims):
    rng = np.random.default_rng(3)
    if dims == 1:
        m = 300
        b = Belief(NAMES, rng.integers(0, 4, m), np.round(rng.uniform(0, 360, (m, 1))), np.full(m, 1 / m),
                   PoseSpace(1))
        grid = PoseGrid(b.space, 1.0)
        bw = np.array([4.0])
    else:
        space = PoseSpace(2)
        grid = PoseGrid(space, 2.0, 2.0)
        m = 400
        cells = rng.integers(0, grid.size, m)
        pts = grid.centres().reshape(-1, 2)[cells]  # particles on cell centres: histogramming is exact
        b = Belief(NAMES, rng.integers(0, 4, m), pts, np.full(m, 1 / m), space)
        bw = np.array([6.0, 5.0])
    mass = grid_density(b, grid, bw)
    assert mass.shape == (4, *grid.shape)
    assert mass.sum() == pytest.approx(1.0)
    assert mass.sum(axis=tuple(range(1, mass.ndim))) == pytest.approx(b.class_probabilities(), abs=1e-9)
    dens = ParzenDensity(b, bw)
    pts = grid.centres().reshape(-1, dims)
    ref = np.stack([dens.pdf(np.full(len(pts), k), pts) for k in range(4)]).reshape(mass.shape) * grid.cell_volume
    assert np.abs(mass - ref).max() <= 0.02 * ref.max()


def test_grid_density_default_bandwidth_and_errors():
    b = uniform_1d(1.0)
    mass = grid_density(b, PoseGrid(b.space, 1.0))
    assert mass == pytest.approx(np.full((4, 360), 1 / 1440))
    with pytest.raises(ValueError, match="bandwidth"):
        ParzenDensity(b, bandwidth=-1.0)
    with pytest.raises(ValueError, match="space"):
        grid_density(b, PoseGrid(PoseSpace(2), 1.0))


@pytest.mark.parametrize("dims", [1, 2])
def test_truncated_sum_equals_dense_sum(dims):
    rng = np.random.default_rng(11)
    if dims == 1:
        m = 500
        b = Belief(NAMES, rng.integers(0, 4, m), rng.uniform(0, 360, (m, 1)), rng.dirichlet(np.ones(m)), PoseSpace(1))
    else:
        b = random_2d(rng, 3000)
        b.poses[:200, 1] = rng.uniform(10, 12, 200)  # crowd the edges: reflected images matter
        b.poses[200:400, 1] = rng.uniform(78, 80, 200)
    dens = ParzenDensity(b)
    c, p = dens.sample(3000, np.random.default_rng(2))
    c = np.concatenate([c, [0]])
    p = np.concatenate([p, p[:1]])
    fast = dens.logpdf(c, p)
    ref = dens._logpdf_dense(c, dens.space.wrap(p))
    assert np.all(np.isfinite(fast))
    assert fast == pytest.approx(ref, abs=1e-9)
    # far from every particle of its class: the exact (finite) log value, not -inf
    lone = ParzenDensity(Belief(("a",), [0], [[0.0] * dims if dims == 1 else [0.0, 10.0]], [1.0], b.space), 1.0)
    far = lone.logpdf([0], [[180.0] if dims == 1 else [180.0, 80.0]])
    assert np.isfinite(far[0]) and far[0] < -1e4


def test_the_one_dimensional_bandwidth_is_the_k_d_tree_figure_to_the_bit():
    """The 1-D path (neighbours in sorted order) gives exactly what a periodic k-d tree gives, for clustered,
    spread, wrapping, duplicated and two-point particle sets."""
    from scipy.spatial import cKDTree

    from avr_nodes.core.density import _nearest_on_circle

    rng = np.random.default_rng(5)
    cases = [np.array([0.0, 359.9]), np.array([10.0, 200.0]), np.array([0.0, 180.0]), np.array([1.0, 181.0, 181.5])]
    for _ in range(300):
        n = int(rng.integers(2, 400))
        centre, spread = rng.uniform(0, 360), rng.choice([0.01, 1.0, 30.0, 400.0])
        pts = np.mod(centre + rng.normal(0, spread, n), 360.0)
        pts[rng.random(n) < 0.2] = pts[0]  # duplicates, as after resampling
        cases.append(pts)
    for pts in cases:
        u = np.unique(pts)
        if u.size < 2:
            continue
        expected = cKDTree(u[:, None], boxsize=[360.0]).query(u[:, None], k=2)[0][:, 1]
        np.testing.assert_array_equal(_nearest_on_circle(u), expected)
    # and through parzen_bandwidth, several classes
    classes = rng.integers(0, 3, 600)
    belief = Belief(("a", "b", "c"), classes, rng.uniform(0, 360, (600, 1)), np.full(600, 1 / 600), PoseSpace(1))
    total = count = 0.0
    for k in range(3):
        u = np.unique(belief.poses[classes == k, 0])
        total += float(cKDTree(u[:, None], boxsize=[360.0]).query(u[:, None], k=2)[0][:, 1].sum())
        count += u.size
    assert parzen_bandwidth(belief)[0] == total / count
