"""Extended Kullback-Leibler distance between states (paper 5.2.1-5.2.2, Eq. 24-30).

A state is a belief (particle set) over (class, pose). Two implementations share one interface:

- :class:`FaithfulEKL` -- the reference, as in the paper: each state is a Parzen density (Eq. 17,
  Gaussian window of fixed width ``bandwidth`` per axis, azimuth wrapped on the circle) and the two
  KL terms of Eq. 29 are Monte Carlo averages (Eq. 30) over ``n_mc`` samples drawn from each
  Parzen density (seeded). Parzen sums are truncated at ``cutoff`` window widths with a k-d tree
  (scipy.spatial.cKDTree); the truncated tail is far below the density floor.
- :class:`FastEKL` -- exact on a gridded density: the Parzen density's mass per cell of a pose grid
  (histogram + scipy.ndimage Gaussian filter). For a stored state ``q`` and every integer grid shift
  ``delta`` at once, ``EKL(p, shift(q, delta)) = sum p log p + sum q log q - (p (x) log q)(delta) -
  (log p (x) q)(delta)`` with ``(x)`` the cross-correlation, computed with one real FFT product per
  stored state (scipy.fft); the class axis is not shifted (the sum over classes is taken in the
  Fourier domain); azimuth is circular; elevation is not periodic, so it is zero-padded to twice its
  length (the padding's log mass is the floor).

Both floor the density at ``floor_ratio`` times the uniform density over (class, pose), so the log
of an empty region is finite: EKL stays >= 0 (each term of the symmetric sum is
``(p - q) (log max(p, f) - log max(q, f)) >= 0``) and is 0 only for identical (floored) densities.

The transformation theta (Eq. 24-26) shifts the pose part of a density by the action
(``theta(s, a)(c, phi) = s(c, phi - a)``, Jacobian 1). Hence
``d(theta(s, a), theta(s_k, a_k)) = d(s, theta(s_k, a_k - a))``: the distance between the current
state moved by a candidate action and a stored pair depends on ``a_k - a`` only, and
:meth:`FastEKL.profiles` returns it for every grid shift in one pass over the stored pairs. Sub-grid
shifts interpolate that profile linearly (:meth:`FastEKL.interpolate`). Elevation shifts are linear
(no reflection at the band edges) for both implementations, so they agree.

Nothing here imports rclpy.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.fft
from scipy import ndimage
from scipy.spatial import cKDTree

from .types import AZIMUTH, ELEVATION, Belief, PoseSpace

EKL_BACKENDS = ("fast", "faithful")

# Up to this many stored pairs the EKL profiles use one batched matrix product (measured fast with 1 and 2
# BLAS threads for 181-1080 spectral cells); above it, multiply-adds (FastEKL.profiles).
_BATCHED_PRODUCT_MAX_PAIRS = 512

# Spacing of the discrete (group) coordinate in the k-d trees, in window widths: far beyond any cutoff.
_GROUP_SPACING = 1.0e3


def theta(belief: Belief, action: np.ndarray) -> Belief:
    """Eq. 24-26: the state shifted by a move. Azimuth is wrapped; elevation is shifted linearly."""
    a = belief.space.check_action(action)
    out = belief.copy()
    out.poses = out.poses + a[None, :]
    out.poses[:, AZIMUTH] = np.mod(out.poses[:, AZIMUTH], 360.0)
    return out


def pose_volume(space: PoseSpace) -> float:
    """Volume of the pose space in degrees^D."""
    if space.dims == 1:
        return 360.0
    lo, hi = space.elevation_range
    return 360.0 * (hi - lo)


def default_bandwidth(space: PoseSpace, n_particles: int, n_classes: int) -> float:
    """Window width (degrees): the spacing of ``n_particles / n_classes`` evenly spread particles per class.

    This is the mean minimal distance of an evenly initialised particle set (the paper's choice, Ref. 5),
    fixed per scenario so that all states are compared with the same window.
    """
    if n_particles <= 0 or n_classes <= 0:
        raise ValueError(f"n_particles and n_classes must be > 0, got {n_particles}, {n_classes}")
    per_class = max(1.0, n_particles / n_classes)
    return float((pose_volume(space) / per_class) ** (1.0 / space.dims))


def _check_positive(name: str, value: float) -> float:
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


# --------------------------------------------------------------------------------------------------
# Fast backend: gridded densities + FFT
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PoseGridSpec:
    """A regular grid over the pose space: ``n_az`` azimuth cells of ``az_step`` degrees (circular),
    and for 2-D ``n_el`` elevation cells of ``el_step`` degrees covering the elevation band."""

    space: PoseSpace
    az_step: float = 1.0
    el_step: float = 5.0

    def __post_init__(self) -> None:
        _check_positive("az_step", self.az_step)
        n = 360.0 / self.az_step
        if abs(n - round(n)) > 1e-6:
            raise ValueError(f"az_step must divide 360 degrees evenly, got {self.az_step}")
        if self.space.dims == 2:
            _check_positive("el_step", self.el_step)
            lo, hi = self.space.elevation_range
            ne = (hi - lo) / self.el_step
            if abs(ne - round(ne)) > 1e-6:
                raise ValueError(f"el_step must divide the elevation band {hi - lo} degrees evenly, got {self.el_step}")

    @property
    def n_az(self) -> int:
        return int(round(360.0 / self.az_step))

    @property
    def n_el(self) -> int:
        lo, hi = self.space.elevation_range
        return int(round((hi - lo) / self.el_step))

    @property
    def shape(self) -> tuple[int, ...]:
        return (self.n_az,) if self.space.dims == 1 else (self.n_az, self.n_el)

    @property
    def padded_shape(self) -> tuple[int, ...]:
        return (self.n_az,) if self.space.dims == 1 else (self.n_az, 2 * self.n_el)

    @property
    def steps(self) -> np.ndarray:
        return np.array([self.az_step] if self.space.dims == 1 else [self.az_step, self.el_step])

    @property
    def cell_volume(self) -> float:
        return float(np.prod(self.steps))

    def cell_index(self, poses: np.ndarray) -> tuple[np.ndarray, ...]:
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, self.space.dims)
        ia = np.floor(np.mod(poses[:, AZIMUTH], 360.0) / self.az_step).astype(np.int64) % self.n_az
        if self.space.dims == 1:
            return (ia,)
        lo, _ = self.space.elevation_range
        ie = np.clip(np.floor((poses[:, ELEVATION] - lo) / self.el_step).astype(np.int64), 0, self.n_el - 1)
        return ia, ie


@functools.lru_cache(maxsize=32)
def _wrapped_window_spectrum(n: int, sigma_cells: float, truncate: float = 4.0) -> np.ndarray:
    """rfft of ``scipy.ndimage``'s Gaussian window (radius ``int(truncate * sigma + 0.5)``, normalised)
    wrapped onto a circle of ``n`` cells (its "wrap" mode: weights beyond the circle add to their cell)."""
    radius = int(truncate * float(sigma_cells) + 0.5)
    x = np.arange(-radius, radius + 1)
    w = np.exp(-0.5 / (float(sigma_cells) ** 2) * x.astype(np.float64) ** 2)
    w /= w.sum()
    circ = np.bincount(x % n, weights=w, minlength=n)
    return scipy.fft.rfft(circ)


def grid_mass(belief: Belief, grid: PoseGridSpec, bandwidth: float) -> np.ndarray:
    """The Parzen density of a belief as mass per grid cell, shape ``(K, *grid.shape)``, summing to 1.

    Particles are binned (their weights summed per cell) and smoothed with the Gaussian window
    (``bandwidth`` degrees, circular in azimuth, zero outside the elevation band); the class axis is not
    smoothed. Mass leaving the elevation band is dropped and the result renormalised.
    """
    k = belief.n_classes
    idx = grid.cell_index(belief.poses)
    # np.bincount adds the weights in input order, as np.add.at does (the same sums, faster)
    flat = np.ravel_multi_index((belief.classes, *idx), (k, *grid.shape))
    hist = np.bincount(flat, weights=belief.weights, minlength=k * int(np.prod(grid.shape))).reshape(k, *grid.shape)
    if grid.space.dims == 1:
        return _circular_mass(hist, grid, bandwidth)
    sigma = [0.0] + [bandwidth / s for s in grid.steps]
    modes = ["constant", "wrap"] + (["constant"] if grid.space.dims == 2 else [])
    return _normalised(np.maximum(ndimage.gaussian_filter(hist, sigma=sigma, mode=modes, truncate=4.0), 0.0))


def _normalised(smooth: np.ndarray, n_batch: int = 0) -> np.ndarray:
    """``smooth`` (*batch, K, *grid) with each belief's block (K, *grid) divided by its sum."""
    total = smooth.reshape(*smooth.shape[:n_batch], -1).sum(axis=-1)
    if np.any(total <= 0):
        raise ValueError("belief has no mass on the pose grid (all weights zero?)")
    return smooth / total.reshape(total.shape + (1,) * (smooth.ndim - n_batch))


def _circular_mass(hist: np.ndarray, grid: PoseGridSpec, bandwidth: float) -> np.ndarray:
    """1-D: histograms (*batch, K, n_az) smoothed with the circular Gaussian window as one FFT product (the same
    window as scipy.ndimage.gaussian_filter with mode "wrap", truncate 4; equal to it to rounding, 1e-16),
    clipped at 0 and normalised per belief."""
    spec = _wrapped_window_spectrum(grid.n_az, bandwidth / grid.az_step)
    smooth = scipy.fft.irfft(scipy.fft.rfft(hist, axis=-1) * spec, n=grid.n_az, axis=-1)
    return _normalised(np.maximum(smooth, 0.0), hist.ndim - 2)


@dataclass
class GridState:
    """A state prepared for the fast distance: mass per cell and its spectra."""

    mass: np.ndarray  # (K, *padded_shape)
    log_mass: np.ndarray  # (K, *padded_shape), floored
    neg_entropy: float  # sum mass * log_mass
    spec_mass: np.ndarray  # rfftn over the pose axes
    spec_log: np.ndarray


@dataclass
class GridBase:
    """Stored states prepared for the fast distance: their conjugate spectra, stored cell-major as
    ``by_cell`` ``(F, 2K, N)`` with F the number of spectral cells (log spectra of the K classes, then mass
    spectra), so that one batched product per query gives every cross-spectrum (:meth:`FastEKL.profiles`);
    ``matrix`` is the same array viewed as ``(2K, N, F)``."""

    by_cell: np.ndarray
    neg_entropy: np.ndarray  # (N,)

    @property
    def matrix(self) -> np.ndarray:
        return self.by_cell.transpose(1, 2, 0)

    @property
    def size(self) -> int:
        return int(self.neg_entropy.shape[0])


class FastEKL:
    """EKL on gridded Parzen densities, all grid shifts at once with the FFT (see module docstring).

    ``single_precision`` (default: for 2-D only) stores the spectra as complex64, halving memory and
    time; distances are then accurate to about 1e-4.
    """

    name = "fast"

    def __init__(self, space: PoseSpace, bandwidth: float, az_step: float = 1.0, el_step: float = 5.0,
                 floor_ratio: float = 1e-4, single_precision: bool | None = None) -> None:
        self.space = space
        self.grid = PoseGridSpec(space, az_step, el_step)
        self.bandwidth = _check_positive("bandwidth", bandwidth)
        self.floor_ratio = _check_positive("floor_ratio", floor_ratio)
        self.single = space.dims == 2 if single_precision is None else bool(single_precision)
        self._cdtype = np.complex64 if self.single else np.complex128

    def _floor(self, n_classes: int) -> float:
        uniform_cell = self.grid.cell_volume / (n_classes * pose_volume(self.space))
        return self.floor_ratio * uniform_cell

    def _axes(self) -> tuple[int, ...]:
        return tuple(range(1, 1 + self.space.dims))

    def prepare(self, belief: Belief, rng: np.random.Generator | None = None) -> GridState:
        """Grid a belief (``rng`` unused: the fast path is deterministic)."""
        mass = grid_mass(belief, self.grid, self.bandwidth)
        floor = self._floor(belief.n_classes)
        log_mass = np.log(np.maximum(mass, floor))
        if self.space.dims == 2:
            pad = ((0, 0), (0, 0), (0, self.grid.n_el))
            mass = np.pad(mass, pad)
            log_mass = np.pad(log_mass, pad, constant_values=math.log(floor))
        neg_entropy = float(np.sum(mass * log_mass))
        axes = self._axes()
        return GridState(mass, log_mass, neg_entropy, scipy.fft.rfftn(mass, axes=axes),
                         scipy.fft.rfftn(log_mass, axes=axes))

    def prepare_many(self, beliefs: list[Belief]) -> list[GridState]:
        """``prepare`` for many beliefs (the stored states of an experience base). 1-D beliefs with the same
        classes are gridded and transformed together (one histogram, one FFT product and two FFTs for all of
        them; the same numbers as one at a time, tested); otherwise one after the other."""
        if not beliefs:
            return []
        k = beliefs[0].n_classes
        if self.space.dims != 1 or any(b.n_classes != k for b in beliefs):
            return [self.prepare(b) for b in beliefs]
        g = self.grid
        n_az, nb = g.n_az, len(beliefs)
        sizes = np.array([b.size for b in beliefs])
        owner = np.repeat(np.arange(nb), sizes)
        cells = g.cell_index(np.concatenate([b.poses for b in beliefs]))[0]
        flat = (owner * k + np.concatenate([b.classes for b in beliefs])) * n_az + cells
        weights = np.concatenate([b.weights for b in beliefs])
        hist = np.bincount(flat, weights=weights, minlength=nb * k * n_az).reshape(nb, k, n_az)
        mass = _circular_mass(hist, g, self.bandwidth)
        log_mass = np.log(np.maximum(mass, self._floor(k)))
        neg = (mass * log_mass).reshape(nb, -1).sum(axis=1)
        spec_mass = scipy.fft.rfft(mass, axis=2)
        spec_log = scipy.fft.rfft(log_mass, axis=2)
        return [GridState(mass[i], log_mass[i], float(neg[i]), spec_mass[i], spec_log[i]) for i in range(nb)]

    def prepare_base(self, states: list[GridState]) -> GridBase:
        if not states:
            raise ValueError("cannot prepare an empty set of stored states")
        # cross(delta) = sum_k P_k conj(LQ_k) + LP_k conj(Q_k): pair (mass, log) of the query with (log, mass).
        stored = np.stack([np.concatenate([s.spec_log, s.spec_mass]) for s in states])  # (N, 2K, *spec)
        n, k2 = stored.shape[:2]
        mat = np.conj(stored.reshape(n, k2, -1)).transpose(1, 0, 2)
        return GridBase(np.ascontiguousarray(mat.transpose(2, 0, 1), dtype=self._cdtype),
                        np.array([s.neg_entropy for s in states]))

    def profiles(self, state: GridState, base: GridBase) -> np.ndarray:
        """``d(state, theta(base_k, delta))`` for every stored state k and every integer grid shift delta.

        Returns ``(N, *padded_shape)``; index ``i`` along an axis is the shift ``i`` cells (azimuth
        circular; elevation index ``j >= n_el`` means ``j - 2 n_el`` cells, i.e. a downward shift).
        """
        spec_shape = state.spec_mass.shape[1:]
        q = np.concatenate([state.spec_mass, state.spec_log]).reshape(2 * state.spec_mass.shape[0], -1)
        q = q.astype(self._cdtype)  # (2K, F)
        if base.size <= _BATCHED_PRODUCT_MAX_PAIRS:
            # per spectral cell f: cross[:, f] = q[:, f] @ by_cell[f] (2K -> N), one batched product for all
            # cells (matmul of (F, 1, 2K) by (F, 2K, N))
            cross = np.matmul(q.T[:, None, :], base.by_cell)[:, 0, :].T
        else:
            # the sum over the 2K terms as plain multiply-adds over (F, N) planes (no BLAS): for many stored
            # pairs the batched product lets OpenBLAS start its threads, which on a busy machine made one
            # product take seconds instead of milliseconds (measured: 1080 cells x 700 pairs, 2 threads)
            cross = np.multiply(q[0][:, None], base.by_cell[:, 0, :])
            tmp = np.empty_like(cross)
            for i in range(1, q.shape[0]):
                np.multiply(q[i][:, None], base.by_cell[:, i, :], out=tmp)
                cross += tmp
            cross = cross.T
        cross = cross.reshape((base.size, *spec_shape))
        corr = scipy.fft.irfftn(cross, s=self.grid.padded_shape, axes=self._axes())
        offset = (state.neg_entropy + base.neg_entropy).astype(corr.dtype)
        np.subtract(offset.reshape((-1,) + (1,) * self.space.dims), corr, out=corr)
        return np.maximum(corr, 0.0, out=corr)

    def interpolate(self, profiles: np.ndarray, shifts: np.ndarray, nearest: bool = False) -> np.ndarray:
        """Distances at continuous shifts by linear interpolation of the integer-shift profiles.

        ``profiles`` (N, *padded_shape); ``shifts`` (..., N, D) degrees (shift of stored state k). Returns
        (..., N). ``nearest=True`` rounds to the nearest grid shift instead (one look-up per value).
        """
        shifts = np.asarray(shifts, dtype=np.float64)
        n = profiles.shape[0]
        flat = profiles.reshape(-1)
        na = self.grid.n_az
        u = np.mod(shifts[..., AZIMUTH] / self.grid.az_step, na)
        if self.space.dims == 1:
            rows = np.arange(n) * na
            if nearest:
                return np.take(flat, rows + np.rint(u).astype(np.int64) % na)
            i0 = np.floor(u).astype(np.int64)
            fa = u - i0
            i0 %= na
            return (1.0 - fa) * np.take(flat, rows + i0) + fa * np.take(flat, rows + (i0 + 1) % na)
        ne2 = 2 * self.grid.n_el
        rows = np.arange(n) * (na * ne2)
        v = np.clip(shifts[..., ELEVATION] / self.grid.el_step, -self.grid.n_el, self.grid.n_el)
        if nearest:
            return np.take(flat, rows + (np.rint(u).astype(np.int64) % na) * ne2 + np.rint(v).astype(np.int64) % ne2)
        fu, fv = np.floor(u), np.floor(v)
        fa, fe = u - fu, v - fv
        i0 = fu.astype(np.int64) % na
        j0 = fv.astype(np.int64) % ne2
        a0 = rows + i0 * ne2
        a1 = rows + ((i0 + 1) % na) * ne2
        j1 = (j0 + 1) % ne2
        vals = np.take(flat, np.stack([a0 + j0, a1 + j0, a0 + j1, a1 + j1]))
        ga, ge = 1.0 - fa, 1.0 - fe
        return (ga * ge) * vals[0] + (fa * ge) * vals[1] + (ga * fe) * vals[2] + (fa * fe) * vals[3]

    def distance(self, a: Belief, b: Belief, rng: np.random.Generator | None = None) -> float:
        """Eq. 29 between two beliefs (no shift)."""
        sa, sb = self.prepare(a), self.prepare(b)
        prof = self.profiles(sa, self.prepare_base([sb]))
        return float(prof[(0,) + (0,) * self.space.dims])


# --------------------------------------------------------------------------------------------------
# Faithful backend: Parzen densities + Monte Carlo
# --------------------------------------------------------------------------------------------------


@dataclass
class ParzenState:
    """A state prepared for the faithful distance: its Parzen density (k-d tree) and MC samples."""

    n_classes: int
    tree: cKDTree  # scaled coordinates (pose / bandwidth, class * spacing), azimuth seam duplicated
    tree_weights: np.ndarray
    sample_classes: np.ndarray  # (n_mc,)
    sample_poses: np.ndarray  # (n_mc, D)
    sample_log_density: np.ndarray  # (n_mc,) log of this state's Parzen density at its own samples


@dataclass
class ParzenBase:
    """Stored states prepared for the faithful distance: one k-d tree over all of them."""

    tree: cKDTree  # coordinates include a group coordinate (pair, class)
    tree_weights: np.ndarray
    sample_classes: np.ndarray  # (N, n_mc)
    sample_poses: np.ndarray  # (N, n_mc, D)
    sample_log_density: np.ndarray  # (N, n_mc)
    n_classes: int

    @property
    def size(self) -> int:
        return int(self.sample_classes.shape[0])


class FaithfulEKL:
    """Eq. 29 with Parzen densities (Eq. 17) and Monte Carlo expectations (Eq. 30), seeded."""

    name = "faithful"

    def __init__(self, space: PoseSpace, bandwidth: float, n_mc: int = 64, floor_ratio: float = 1e-4,
                 cutoff: float = 5.0) -> None:
        self.space = space
        self.bandwidth = _check_positive("bandwidth", bandwidth)
        if int(n_mc) < 1:
            raise ValueError(f"n_mc (Monte Carlo samples per state) must be >= 1, got {n_mc}")
        self.n_mc = int(n_mc)
        self.floor_ratio = _check_positive("floor_ratio", floor_ratio)
        self.cutoff = _check_positive("cutoff", cutoff)
        d = space.dims
        self._log_norm = -d * math.log(math.sqrt(2.0 * math.pi) * self.bandwidth)

    def _log_floor(self, n_classes: int) -> float:
        return math.log(self.floor_ratio / (n_classes * pose_volume(self.space)))

    def _scaled(self, poses: np.ndarray, group: np.ndarray) -> np.ndarray:
        pts = np.asarray(poses, dtype=np.float64) / self.bandwidth
        return np.column_stack([pts, group.astype(np.float64) * _GROUP_SPACING])

    def _tree(self, classes: np.ndarray, poses: np.ndarray, weights: np.ndarray,
              group: np.ndarray) -> tuple[cKDTree, np.ndarray]:
        """A k-d tree over particles; particles near the azimuth seam are duplicated at +-360."""
        del classes
        poses = np.array(poses, dtype=np.float64)
        poses[:, AZIMUTH] = np.mod(poses[:, AZIMUTH], 360.0)
        reach = self.cutoff * self.bandwidth
        low = poses[:, AZIMUTH] < reach
        high = poses[:, AZIMUTH] > 360.0 - reach
        p_low = poses[low].copy()
        p_low[:, AZIMUTH] += 360.0
        p_high = poses[high].copy()
        p_high[:, AZIMUTH] -= 360.0
        all_poses = np.concatenate([poses, p_low, p_high])
        all_group = np.concatenate([group, group[low], group[high]])
        all_w = np.concatenate([weights, weights[low], weights[high]])
        return cKDTree(self._scaled(all_poses, all_group)), all_w

    def _log_density(self, tree: cKDTree, weights: np.ndarray, poses: np.ndarray, group: np.ndarray,
                     n_classes: int) -> np.ndarray:
        """Floored log Parzen density at query points (poses in degrees, group ids)."""
        q = np.array(poses, dtype=np.float64).reshape(-1, self.space.dims)
        q[:, AZIMUTH] = np.mod(q[:, AZIMUTH], 360.0)
        qtree = cKDTree(self._scaled(q, np.asarray(group).reshape(-1)))
        pairs = tree.sparse_distance_matrix(qtree, self.cutoff, output_type="ndarray")
        dens = np.bincount(pairs["j"], weights=weights[pairs["i"]] * np.exp(-0.5 * pairs["v"] ** 2),
                           minlength=q.shape[0])
        with np.errstate(divide="ignore"):
            logd = np.log(dens) + self._log_norm
        return np.maximum(logd, self._log_floor(n_classes))

    def prepare(self, belief: Belief, rng: np.random.Generator) -> ParzenState:
        """Build the Parzen density of a belief and draw ``n_mc`` samples from it (Eq. 30)."""
        w = belief.weights / belief.weights.sum()
        tree, tw = self._tree(belief.classes, belief.poses, w, belief.classes)
        pick = rng.choice(belief.size, size=self.n_mc, p=w)
        sc = belief.classes[pick]
        sp = belief.poses[pick] + rng.normal(0.0, self.bandwidth, size=(self.n_mc, self.space.dims))
        sp[:, AZIMUTH] = np.mod(sp[:, AZIMUTH], 360.0)
        logd = self._log_density(tree, tw, sp, sc, belief.n_classes)
        return ParzenState(belief.n_classes, tree, tw, sc, sp, logd)

    def prepare_base(self, states: list[ParzenState], beliefs: list[Belief]) -> ParzenBase:
        """Stack prepared stored states; one k-d tree over all their particles (group = pair, class)."""
        if not states:
            raise ValueError("cannot prepare an empty set of stored states")
        k = states[0].n_classes
        classes = np.concatenate([b.classes for b in beliefs])
        poses = np.concatenate([b.poses for b in beliefs])
        weights = np.concatenate([b.weights / b.weights.sum() for b in beliefs])
        pair = np.concatenate([np.full(b.size, i, dtype=np.int64) for i, b in enumerate(beliefs)])
        tree, tw = self._tree(classes, poses, weights, pair * k + classes)
        return ParzenBase(tree, tw, np.stack([s.sample_classes for s in states]),
                          np.stack([s.sample_poses for s in states]),
                          np.stack([s.sample_log_density for s in states]), k)

    def shifted_distances(self, state: ParzenState, base: ParzenBase, shifts: np.ndarray) -> np.ndarray:
        """``d(state, theta(base_k, shift_k))`` for shifts (..., N, D) degrees; returns (...,N)."""
        shifts = np.asarray(shifts, dtype=np.float64)
        lead = shifts.shape[:-2]
        n, d = base.size, self.space.dims
        sh = shifts.reshape(-1, n, d)  # (C, N, D)
        c = sh.shape[0]
        m = self.n_mc
        k = base.n_classes
        # KL(state || theta(base_k)): samples y of the state, evaluated in base_k at y - shift.
        y = state.sample_poses[None, None, :, :] - sh[:, :, None, :]  # (C, N, m, D)
        gy = (np.arange(n)[None, :, None] * k + state.sample_classes[None, None, :])
        gy = np.broadcast_to(gy, (c, n, m))
        log_q_y = self._log_density(base.tree, base.tree_weights, y.reshape(-1, d), gy.reshape(-1), k)
        kl1 = state.sample_log_density.mean() - log_q_y.reshape(c, n, m).mean(axis=2)
        # KL(theta(base_k) || state): samples z of base_k moved by the shift, evaluated in the state.
        z = base.sample_poses[None] + sh[:, :, None, :]
        gz = np.broadcast_to(base.sample_classes[None], (c, n, m))
        log_p_z = self._log_density(state.tree, state.tree_weights, z.reshape(-1, d), gz.reshape(-1), k)
        kl2 = base.sample_log_density.mean(axis=1)[None, :] - log_p_z.reshape(c, n, m).mean(axis=2)
        return (kl1 + kl2).reshape(lead + (n,))

    def distance_prepared(self, a: ParzenState, b: ParzenState) -> float:
        """Eq. 29 between two prepared states (symmetric in its arguments by construction)."""
        k = a.n_classes
        kl_ab = a.sample_log_density.mean() - self._log_density(
            b.tree, b.tree_weights, a.sample_poses, a.sample_classes, k).mean()
        kl_ba = b.sample_log_density.mean() - self._log_density(
            a.tree, a.tree_weights, b.sample_poses, b.sample_classes, k).mean()
        return float(kl_ab + kl_ba)

    def distance(self, a: Belief, b: Belief, rng: np.random.Generator | None = None) -> float:
        """Eq. 29 between two beliefs; ``rng`` seeds the Monte Carlo samples (default seed 0)."""
        rng = np.random.default_rng(0) if rng is None else rng
        return self.distance_prepared(self.prepare(a, rng), self.prepare(b, rng))


def make_ekl(name: str, space: PoseSpace, bandwidth: float, az_step: float = 1.0, el_step: float = 5.0,
             n_mc: int = 64, floor_ratio: float = 1e-4) -> FastEKL | FaithfulEKL:
    """The EKL backend by name: ``fast`` or ``faithful``."""
    if name == "fast":
        return FastEKL(space, bandwidth, az_step=az_step, el_step=el_step, floor_ratio=floor_ratio)
    if name == "faithful":
        return FaithfulEKL(space, bandwidth, n_mc=n_mc, floor_ratio=floor_ratio)
    raise ValueError(f"unknown EKL backend {name!r}; known: {', '.join(EKL_BACKENDS)}")
