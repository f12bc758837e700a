"""Continuous densities from particle sets (paper 4.3, Eq. 17).

The belief is a weighted particle set over (class, pose). Its Parzen estimate places a Gaussian
window on the pose of every particle and keeps the class discrete:

    p(c, q) = sum_{i: c_i = c} w_i g(q - x_i),   g = N(0, diag(sigma^2))

(Eq. 17 with weights; after resampling all w_i = 1/M and this is Eq. 17 literally). The density is
with respect to (counting measure on the classes) x (Lebesgue measure on the pose in degrees^D), so
it integrates to 1 over all classes and the pose space.

- Azimuth is periodic: the window is wrapped (the nearest three images of the Gaussian are summed,
  exact for any sigma up to ~120 degrees).
- Elevation is bounded and not periodic: the window is reflected at the band edges (the same rule
  as ``PoseSpace.wrap`` and the particle filter's motion model), so no mass leaks out of the band.

The window width comes from the mean minimal distance of the samples (Ref. 5 of the paper):
``parzen_bandwidth``. ``grid_density`` evaluates the same density as probability mass per cell of a
regular ``grid.PoseGrid`` (histogram + Gaussian smoothing), which is what the exact entropy reward and the
fast extended-KL distance use.
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial import cKDTree
from scipy.special import logsumexp

from .angles import AZIMUTH, ELEVATION, wrap_azimuth, wrap_signed
from .grid import PoseGrid
from .types import Belief, PoseSpace

__all__ = ["MIN_BANDWIDTH_DEG", "ParzenDensity", "PoseGrid", "grid_density", "parzen_bandwidth"]

#: Smallest window sigma in degrees: a collapsed belief (all particles on one pose) still gets a
#: proper density instead of a delta.
MIN_BANDWIDTH_DEG = 0.5
#: Largest azimuth window sigma in degrees (beyond it the wrapped window is practically uniform).
MAX_AZIMUTH_BANDWIDTH_DEG = 90.0

_LOG_SQRT_2PI = 0.5 * np.log(2.0 * np.pi)
_CHUNK_ENTRIES = 1 << 21  # query x particle entries evaluated at once in ParzenDensity.logpdf


def parzen_bandwidth(belief: Belief, min_sigma: float = MIN_BANDWIDTH_DEG) -> np.ndarray:
    """Parzen window sigma (degrees) per pose axis, shape (D,), by the mean minimal distance.

    For every particle the distance (degrees, azimuth on the circle) to the nearest *distinct*
    particle of the same class is found with a k-d tree (periodic box in azimuth); particles of
    different classes are infinitely far apart, since the class is a discrete part of the state.
    The mean over all particles of all classes that have a neighbour is the window sigma. Both
    axes are measured in degrees, so the window is isotropic: the same sigma on every axis.
    Duplicates (a freshly resampled set) are merged first, so they do not give distance 0;
    particles of weight 0 do not count.

    The result is at least ``min_sigma`` (a collapsed belief, or one particle per class, gets
    ``min_sigma``), at most ``MAX_AZIMUTH_BANDWIDTH_DEG`` in azimuth and the band width in elevation.
    """
    if not min_sigma > 0:
        raise ValueError(f"min_sigma must be > 0 degrees, got {min_sigma}")
    space = belief.space
    d = space.dims
    keep = np.asarray(belief.weights) > 0
    poses = np.asarray(belief.poses, dtype=np.float64).reshape(belief.size, d)[keep]
    classes = np.asarray(belief.classes)[keep]
    data = poses.copy()
    data[:, AZIMUTH] = wrap_azimuth(data[:, AZIMUTH], strict=True)
    boxsize = [360.0]
    if d == 2:
        lo, hi = space.elevation_range
        # Shift the band to [0, width]; a box of 3 widths never wraps a distance (non-periodic).
        data[:, ELEVATION] = np.clip(data[:, ELEVATION], lo, hi) - lo
        boxsize.append(3.0 * (hi - lo))
    total = 0.0
    count = 0
    for k in np.unique(classes):
        if d == 1:  # on the circle the nearest distinct neighbour is one of the two beside it in sorted order
            pts = np.unique(data[classes == k, AZIMUTH])
            if pts.shape[0] < 2:
                continue
            nearest = _nearest_on_circle(pts)
        else:
            pts = np.unique(data[classes == k], axis=0)
            if pts.shape[0] < 2:
                continue
            nearest = cKDTree(pts, boxsize=boxsize).query(pts, k=2)[0][:, 1]
        total += float(nearest.sum())
        count += pts.shape[0]
    sigma = total / count if count else min_sigma
    out = np.full(d, max(sigma, min_sigma), dtype=np.float64)
    out[AZIMUTH] = min(out[AZIMUTH], MAX_AZIMUTH_BANDWIDTH_DEG)
    if d == 2:
        lo, hi = space.elevation_range
        out[ELEVATION] = min(out[ELEVATION], max(hi - lo, min_sigma))
    return out


def _nearest_on_circle(pts: np.ndarray) -> np.ndarray:
    """For sorted distinct azimuths in [0, 360) (at least two), the distance of each to its nearest other one on
    the circle: what ``cKDTree(pts[:, None], boxsize=[360]).query(k=2)`` gives, to the bit (the same
    differences, wrapped by the same rule: beyond +-180 by 360), without building a tree per class per step."""
    half, full = 180.0, 360.0

    def wrapped(diff: np.ndarray) -> np.ndarray:
        return np.abs(np.where(diff < -half, full + diff, np.where(diff > half, diff - full, diff)))

    left = wrapped(pts - np.roll(pts, 1))  # to the neighbour below (the last one for the first)
    right = wrapped(pts - np.roll(pts, -1))  # to the neighbour above (the first one for the last)
    return np.minimum(left, right)


def _check_bandwidth(bandwidth: np.ndarray | float | None, belief: Belief) -> np.ndarray:
    d = belief.space.dims
    if bandwidth is None:
        return parzen_bandwidth(belief)
    bw = np.asarray(bandwidth, dtype=np.float64).reshape(-1)
    if bw.size == 1:
        bw = np.full(d, float(bw[0]))
    if bw.shape != (d,) or not np.all(np.isfinite(bw)) or np.any(bw <= 0):
        raise ValueError(f"bandwidth must be a positive scalar or {d} positive sigmas in degrees "
                         f"{belief.space.axis_names}, got {np.asarray(bandwidth).tolist()}")
    return bw


class ParzenDensity:
    """The Parzen estimate (Eq. 17) of a belief: evaluate it anywhere, sample from it.

    ``bandwidth`` is the window sigma in degrees (scalar or per axis); default ``parzen_bandwidth``.
    """

    def __init__(self, belief: Belief, bandwidth: np.ndarray | float | None = None) -> None:
        belief.validate()
        self.belief = belief
        self.space: PoseSpace = belief.space
        self.n_classes = belief.n_classes
        self.bandwidth = _check_bandwidth(bandwidth, belief)
        w = np.asarray(belief.weights, dtype=np.float64)
        w = w / w.sum()
        keep = w > 0
        self._classes = belief.classes[keep]
        self._poses = self.space.wrap(belief.poses[keep])
        self._weights = w[keep]
        with np.errstate(divide="ignore"):
            self._log_weights = np.log(self._weights)
        self._by_class = [np.flatnonzero(self._classes == k) for k in range(self.n_classes)]
        self._log_norm = float(self.space.dims * _LOG_SQRT_2PI + np.log(self.bandwidth).sum())

    def _log_kernel(self, q: np.ndarray, x: np.ndarray) -> np.ndarray:
        """log g(q - x) for queries q (n, D) and particles x (m, D): (n, m)."""
        s = self.bandwidth
        diff = q[:, None, AZIMUTH] - x[None, :, AZIMUTH]
        diff = wrap_signed(diff, lower_closed=True)  # nearest image, in [-180, 180)
        z0 = diff / s[AZIMUTH]
        zp = (diff + 360.0) / s[AZIMUTH]
        zm = (diff - 360.0) / s[AZIMUTH]
        out = np.logaddexp(np.logaddexp(-0.5 * z0 * z0, -0.5 * zp * zp), -0.5 * zm * zm)
        if self.space.dims == 2:
            lo, hi = self.space.elevation_range
            e = x[None, :, ELEVATION]
            qe = q[:, None, ELEVATION]
            s1 = s[ELEVATION]
            a = -0.5 * ((qe - e) / s1) ** 2
            b = -0.5 * ((qe - (2.0 * lo - e)) / s1) ** 2  # mirror image below the band
            c = -0.5 * ((qe - (2.0 * hi - e)) / s1) ** 2  # mirror image above the band
            out = out + np.logaddexp(np.logaddexp(a, b), c)
        return out - self._log_norm

    def logpdf(self, classes: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """log p(class, pose), shape (n,): classes (n,) ints, poses (n, D) degrees.

        Poses outside the space are wrapped into it first (azimuth modulo 360, elevation
        reflected). Windows are summed over the particles within ``CUTOFF`` sigmas (k-d tree; the
        rest contributes less than exp(-CUTOFF^2 / 2) relatively); a point with no particle that
        near gets the exact (dense, log-space) sum, so it is very negative but finite, and -inf
        only where its class has no particle at all.
        """
        classes = np.asarray(classes, dtype=np.int64).reshape(-1)
        n = classes.shape[0]
        poses = np.asarray(poses, dtype=np.float64)
        if poses.size != n * self.space.dims:
            raise ValueError(f"poses must have shape ({n}, {self.space.dims}) to match classes ({n},), got {poses.shape}")
        q = self.space.wrap(poses.reshape(n, self.space.dims))
        if n and (classes.min() < 0 or classes.max() >= self.n_classes):
            raise ValueError(f"classes must lie in [0, {self.n_classes}), got [{classes.min()}, {classes.max()}]")
        if n == 0:
            return np.zeros(0)
        if self.bandwidth[AZIMUTH] * self.CUTOFF >= 180.0:
            return self._logpdf_dense(classes, q)
        out = self._logpdf_sparse(classes, q)
        missing = np.flatnonzero(~np.isfinite(out))
        if missing.size:
            out[missing] = self._logpdf_dense(classes[missing], q[missing])
        return out

    CUTOFF = 8.0

    def _tree_coords(self, classes: np.ndarray, poses: np.ndarray) -> np.ndarray:
        s = self.bandwidth
        cols = [wrap_azimuth(poses[:, AZIMUTH], strict=True) / s[AZIMUTH]]
        cols[0][cols[0] >= self._box[0]] = 0.0
        if self.space.dims == 2:
            lo, _ = self.space.elevation_range
            cols.append((poses[:, ELEVATION] - lo) / s[ELEVATION] + self.CUTOFF + 1.0)
        cols.append(classes * 4.0 * self.CUTOFF)
        return np.column_stack(cols)

    def _build_tree(self) -> None:
        s = self.bandwidth
        cls, pos, w = self._classes, self._poses, self._weights
        box = [360.0 / s[AZIMUTH]]
        if self.space.dims == 2:
            lo, hi = self.space.elevation_range
            reach = self.CUTOFF * s[ELEVATION]
            e = pos[:, ELEVATION]
            below = np.flatnonzero(e - lo < reach)
            above = np.flatnonzero(hi - e < reach)
            pb = pos[below].copy()
            pb[:, ELEVATION] = 2.0 * lo - pb[:, ELEVATION]
            pa = pos[above].copy()
            pa[:, ELEVATION] = 2.0 * hi - pa[:, ELEVATION]
            cls = np.concatenate([cls, cls[below], cls[above]])
            pos = np.concatenate([pos, pb, pa])
            w = np.concatenate([w, w[below], w[above]])
            box.append(3.0 * ((hi - lo) / s[ELEVATION] + 2.0 * (self.CUTOFF + 1.0)))
        box.append(3.0 * 4.0 * self.CUTOFF * self.n_classes)
        self._box = box
        self._tree = cKDTree(self._tree_coords(cls, pos), boxsize=box)
        self._tree_weights = w

    def _logpdf_sparse(self, classes: np.ndarray, q: np.ndarray) -> np.ndarray:
        if not hasattr(self, "_tree"):
            self._build_tree()
        qtree = cKDTree(self._tree_coords(classes, q), boxsize=self._box)
        pairs = self._tree.sparse_distance_matrix(qtree, self.CUTOFF, output_type="ndarray")
        contrib = self._tree_weights[pairs["i"]] * np.exp(-0.5 * pairs["v"] ** 2)
        total = np.bincount(pairs["j"], weights=contrib, minlength=classes.shape[0])
        with np.errstate(divide="ignore"):
            return np.log(total) - self._log_norm

    def _logpdf_dense(self, classes: np.ndarray, q: np.ndarray) -> np.ndarray:
        n = classes.shape[0]
        out = np.full(n, -np.inf)
        for k in range(self.n_classes):
            qi = np.flatnonzero(classes == k)
            pi = self._by_class[k]
            if qi.size == 0 or pi.size == 0:
                continue
            x = self._poses[pi]
            lw = self._log_weights[pi]
            step = max(1, _CHUNK_ENTRIES // pi.size)
            for start in range(0, qi.size, step):
                sel = qi[start:start + step]
                out[sel] = logsumexp(self._log_kernel(q[sel], x) + lw[None, :], axis=1)
        return out

    def pdf(self, classes: np.ndarray, poses: np.ndarray) -> np.ndarray:
        return np.exp(self.logpdf(classes, poses))

    def sample(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Draw n points (classes (n,), poses (n, D)) from the density: a particle by weight plus
        window noise, brought into the space by ``PoseSpace.wrap`` (wrapping/reflection matches the
        window's images, so the samples follow ``logpdf`` exactly)."""
        if int(n) < 0:
            raise ValueError(f"n must be >= 0, got {n}")
        idx = rng.choice(self._weights.size, size=int(n), p=self._weights)
        noise = rng.standard_normal((int(n), self.space.dims)) * self.bandwidth[None, :]
        return self._classes[idx].copy(), self.space.wrap(self._poses[idx] + noise)


def grid_density(belief: Belief, grid: PoseGrid, bandwidth: np.ndarray | float | None = None) -> np.ndarray:
    """The Parzen density's probability mass per (class, cell): shape (K, *grid.shape), sums to 1.

    The weighted particles are histogrammed into the cells and smoothed with the Gaussian window
    (sigma in cells = bandwidth / step): wrapped in azimuth, reflected at the elevation band edges
    (the same images as ``ParzenDensity``). The histogram moves each particle to its cell centre,
    an error of at most half a cell. Divide by ``grid.cell_volume`` for a density value.
    """
    if grid.space != belief.space:
        raise ValueError(f"grid space {grid.space} differs from the belief's space {belief.space}")
    belief.validate()
    bw = _check_bandwidth(bandwidth, belief)
    k = belief.n_classes
    flat = belief.classes * grid.size + grid.index(belief.poses)
    w = np.asarray(belief.weights, dtype=np.float64)
    mass = np.bincount(flat, weights=w, minlength=k * grid.size).reshape((k, *grid.shape))
    steps = grid.steps
    mass = gaussian_filter1d(mass, bw[AZIMUTH] / steps[AZIMUTH], axis=1, mode="wrap")
    if grid.dims == 2:
        mass = gaussian_filter1d(mass, bw[ELEVATION] / steps[ELEVATION], axis=2, mode="reflect")
    np.maximum(mass, 0.0, out=mass)
    total = mass.sum()
    return mass / total
