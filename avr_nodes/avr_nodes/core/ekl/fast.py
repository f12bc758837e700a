"""Fast EKL backend: exact Eq. 29 on gridded Parzen densities, every grid shift at once with the FFT.

The Parzen density's mass per cell of a pose grid (histogram + scipy.ndimage Gaussian filter; cells start
at multiples of the step, ``grid.PoseGrid(centred=False)``). For a stored state ``q`` and every integer grid
shift ``delta`` at once, ``EKL(p, shift(q, delta)) = sum p log p + sum q log q - (p (x) log q)(delta) -
(log p (x) q)(delta)`` with ``(x)`` the cross-correlation, computed with one real FFT product per stored
state (scipy.fft); the class axis is not shifted (the sum over classes is taken in the Fourier domain);
azimuth is circular; elevation is not periodic, so it is zero-padded to twice its length (the padding's log
mass is the floor). The density is floored at ``floor_ratio`` times the uniform density over (class, pose),
so EKL stays >= 0 and is 0 only for identical (floored) densities.

:meth:`FastEKL.profiles` gives ``d(s, theta(s_k, delta))`` for every grid shift in one pass over the stored
pairs; sub-grid shifts interpolate that profile linearly (:meth:`FastEKL.interpolate`). Elevation shifts are
linear (no reflection at the band edges), as in the faithful backend. Nothing here imports rclpy.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.fft
from scipy import ndimage

from ..angles import AZIMUTH, ELEVATION
from ..experience import ExperienceBase
from ..grid import PoseGrid
from ..types import Belief, PoseSpace
from .backend import PairDistances, check_positive, elevation_cells, grid_moves, pose_volume

__all__ = ["FastEKL", "FastPairs", "GridBase", "GridState", "grid_mass", "padded_shape"]

# Up to this many stored pairs the EKL profiles use one batched matrix product (measured fast with 1 and 2
# BLAS threads for 181-1080 spectral cells); above it, multiply-adds (FastEKL.profiles).
_BATCHED_PRODUCT_MAX_PAIRS = 512


def padded_shape(grid: PoseGrid) -> tuple[int, ...]:
    """The shape of a profile: the grid with the elevation axis zero-padded to twice its length."""
    return (grid.n_az,) if grid.dims == 1 else (grid.n_az, 2 * grid.n_el)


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


def grid_mass(belief: Belief, grid: PoseGrid, bandwidth: float) -> np.ndarray:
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


def _circular_mass(hist: np.ndarray, grid: PoseGrid, bandwidth: float) -> np.ndarray:
    """1-D: histograms (*batch, K, n_az) smoothed with the circular Gaussian window as one FFT product (the same
    window as scipy.ndimage.gaussian_filter with mode "wrap", truncate 4; equal to it to rounding, 1e-16),
    clipped at 0 and normalised per belief."""
    spec = _wrapped_window_spectrum(grid.n_az, bandwidth / grid.azimuth_step)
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
        self.grid = PoseGrid(space, az_step, el_step, centred=False)
        self.bandwidth = check_positive("bandwidth", bandwidth)
        self.floor_ratio = check_positive("floor_ratio", floor_ratio)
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
        corr = scipy.fft.irfftn(cross, s=padded_shape(self.grid), axes=self._axes())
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
        u = np.mod(shifts[..., AZIMUTH] / self.grid.azimuth_step, na)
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
        v = np.clip(shifts[..., ELEVATION] / self.grid.elevation_step, -self.grid.n_el, self.grid.n_el)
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


    def prepare_pairs(self, experience: ExperienceBase, seed: int = 0) -> FastPairs:
        """The stored states gridded and transformed together (``prepare_many``, ``prepare_base``), cached in
        ``experience`` per backend setting (``seed`` unused: the fast path is deterministic)."""
        key = ("fast", self.bandwidth, self.grid.azimuth_step, self.grid.elevation_step, self.floor_ratio, self.single)
        return experience.prepared(
            key, lambda e: FastPairs(self, self.prepare_base(self.prepare_many(e.beliefs())), e.actions))


@dataclass
class FastPairs:
    """An experience base prepared for the fast backend: the stored spectra and the stored moves (N, D)."""

    backend: FastEKL
    base: GridBase
    actions: np.ndarray
    _grid_1d: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict, repr=False)

    @property
    def size(self) -> int:
        return self.base.size

    def query(self, belief: Belief, rng: np.random.Generator) -> FastQuery:
        """The distance profiles of ``belief`` against every stored state (``rng`` unused)."""
        return FastQuery(self, self.backend.profiles(self.backend.prepare(belief), self.base))

    def grid_index_1d(self, stride: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """1-D action-grid look-up, fixed per base and stride: (1 - frac (N, 1), frac (N, 1), flat index (J, N))."""
        if stride not in self._grid_1d:
            g = self.backend.grid
            n = self.actions.shape[0]
            ja = np.arange(0, g.n_az, stride)
            u = np.mod(self.actions[:, AZIMUTH] / g.azimuth_step, g.n_az)
            i0 = np.floor(u).astype(np.int64)
            frac = (u - i0)[:, None]
            idx = (i0[None, :] - ja[:, None]) % g.n_az + (np.arange(n) * g.n_az)[None, :]
            self._grid_1d[stride] = (1.0 - frac, frac, idx)
        return self._grid_1d[stride]


class FastQuery(PairDistances):
    """One state's distance profiles against the stored states (:meth:`FastEKL.profiles`)."""

    def __init__(self, pairs: FastPairs, profiles: np.ndarray) -> None:
        self.pairs = pairs
        self.profiles = profiles
        self.actions = pairs.actions

    def at_shifts(self, shifts: np.ndarray) -> np.ndarray:
        return self.pairs.backend.interpolate(self.profiles, shifts)

    def on_grid(self, lo: np.ndarray, hi: np.ndarray, stride: int) -> tuple[np.ndarray, np.ndarray]:
        """Moves on the grid shift every stored pair's profile by whole cells, so the look-up indices are
        separable. 1-D: exact linear interpolation (the fractional part of a_k is the same for every grid
        move); 2-D: the nearest grid shift (half a cell at most)."""
        g = self.pairs.backend.grid
        profiles = self.profiles
        n = profiles.shape[0]
        cand = grid_moves(g, lo, hi, stride)
        if g.dims == 1:
            keep, frac, idx = self.pairs.grid_index_1d(stride)
            if profiles.dtype != keep.dtype:  # single precision: stay in float32 on the grid
                keep, frac = keep.astype(profiles.dtype), frac.astype(profiles.dtype)
            exact = keep * profiles + frac * np.roll(profiles, -1, axis=1)  # value at shift i + frac
            return cand, np.take(exact.reshape(-1), idx)
        a = self.actions
        ja = np.arange(g.n_az)
        u = np.mod(a[:, AZIMUTH] / g.azimuth_step, g.n_az)
        ne, ne2 = g.n_el, 2 * g.n_el
        iu = np.rint(u).astype(np.int64)
        iv = np.rint(a[:, ELEVATION] / g.elevation_step).astype(np.int64)
        idx_a = ((iu[None, :] - ja[:, None]) % g.n_az) * ne2 + (np.arange(n) * g.n_az * ne2)[None, :]
        idx_e = np.clip(iv[None, :] - elevation_cells(g, lo, hi)[:, None], -ne, ne) % ne2
        return cand, np.take(profiles.reshape(-1), (idx_a[:, None, :] + idx_e[None, :, :]).reshape(-1, n))
