"""Faithful EKL backend: Eq. 29 as in the paper, with Parzen densities and Monte Carlo expectations.

Each state is a Parzen density (Eq. 17, Gaussian window of fixed width ``bandwidth`` per axis, azimuth
wrapped on the circle) and the two KL terms of Eq. 29 are Monte Carlo averages (Eq. 30) over ``n_mc``
samples drawn from each Parzen density (seeded). Parzen sums are truncated at ``cutoff`` window widths with
a k-d tree (scipy.spatial.cKDTree); the truncated tail is far below the density floor (``floor_ratio`` times
the uniform density over (class, pose)). Elevation shifts are linear (no reflection at the band edges), as
in the fast backend. Nothing here imports rclpy.

``table_step`` (1-D only; None: the exact truncated sums): each Parzen density is tabulated once per state on a
circular grid of that step (its particle weights linearly binned, then circularly convolved with the sampled
Gaussian window by FFT, ``scipy.fft``) and its log is linearly interpolated at the Monte Carlo samples. With a
step of a sixteenth of the window the log densities agree with the exact sums within a few 1e-2 above the floor
(the exact sums stop at ``cutoff`` windows, the table does not) and the distances within 1e-3 relative (tested); the
expectations stay Monte Carlo (Eq. 30). It makes a decision against a few hundred stored states take milliseconds
instead of seconds when the window is wide (the cups' 30 degrees: the k-d tree's cutoff then prunes nothing).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import fft as sfft
from scipy.spatial import cKDTree

from ..angles import AZIMUTH, wrap_azimuth
from ..experience import ExperienceBase
from ..grid import PoseGrid
from ..types import Belief, PoseSpace
from .backend import PairDistances, check_positive, grid_moves, pose_volume

__all__ = ["FaithfulEKL", "ParzenBase", "ParzenPairs", "ParzenState"]

# Spacing of the discrete (group) coordinate in the k-d trees, in window widths: far beyond any cutoff.
_GROUP_SPACING = 1.0e3
# Candidate moves per batch of the action grid (PairDistances.on_grid), as many as one random-search round.
_GRID_BATCH = 16


@dataclass
class ParzenState:
    """A state prepared for the faithful distance: its Parzen density (k-d tree) and MC samples."""

    n_classes: int
    tree: cKDTree  # scaled coordinates (pose / bandwidth, class * spacing), azimuth seam duplicated
    tree_weights: np.ndarray
    sample_classes: np.ndarray  # (n_mc,)
    sample_poses: np.ndarray  # (n_mc, D)
    sample_log_density: np.ndarray  # (n_mc,) log of this state's Parzen density at its own samples
    table: np.ndarray | None = None  # (n_classes, cells) floored log density on the table grid (table_step)


@dataclass
class ParzenBase:
    """Stored states prepared for the faithful distance: one k-d tree over all of them."""

    tree: cKDTree  # coordinates include a group coordinate (pair, class)
    tree_weights: np.ndarray
    sample_classes: np.ndarray  # (N, n_mc)
    sample_poses: np.ndarray  # (N, n_mc, D)
    sample_log_density: np.ndarray  # (N, n_mc)
    n_classes: int
    tables: np.ndarray | None = None  # (N * n_classes, cells) float32, with table_step

    @property
    def size(self) -> int:
        return int(self.sample_classes.shape[0])


class FaithfulEKL:
    """Eq. 29 with Parzen densities (Eq. 17) and Monte Carlo expectations (Eq. 30), seeded.

    ``az_step``, ``el_step``: the action grid of :meth:`PairDistances.on_grid` (degrees); the distances
    themselves are not gridded.
    """

    name = "faithful"

    def __init__(self, space: PoseSpace, bandwidth: float, n_mc: int = 64, floor_ratio: float = 1e-4,
                 cutoff: float = 5.0, az_step: float = 1.0, el_step: float = 5.0,
                 table_step: float | None = None) -> None:
        self.space = space
        self.grid = PoseGrid(space, az_step, el_step, centred=False)
        self.bandwidth = check_positive("bandwidth", bandwidth)
        if int(n_mc) < 1:
            raise ValueError(f"n_mc (Monte Carlo samples per state) must be >= 1, got {n_mc}")
        self.n_mc = int(n_mc)
        self.floor_ratio = check_positive("floor_ratio", floor_ratio)
        self.cutoff = check_positive("cutoff", cutoff)
        d = space.dims
        self._log_norm = -d * math.log(math.sqrt(2.0 * math.pi) * self.bandwidth)
        self.table_step: float | None = None
        self._kernel_fft: np.ndarray | None = None
        self._cells = 0
        if table_step is not None:
            if space.dims != 1:
                raise ValueError("table_step (tabulated Parzen densities) is for 1-D pose spaces only; leave it None")
            step = 360.0 / math.ceil(360.0 / check_positive("table_step", table_step))  # whole cells on the circle
            cells = round(360.0 / step)
            offset = np.minimum(np.arange(cells), cells - np.arange(cells)) * step  # circular distance of each cell
            kernel = np.exp(-0.5 * (offset / self.bandwidth) ** 2 + self._log_norm)
            self.table_step, self._kernel_fft, self._cells = step, sfft.rfft(kernel), cells

    # ------------------------------------------------------------------ tabulated densities (table_step)
    def _table(self, classes: np.ndarray, poses: np.ndarray, weights: np.ndarray, n_classes: int) -> np.ndarray:
        """The floored log Parzen density of every class on the table grid: (n_classes, cells)."""
        assert self.table_step is not None and self._kernel_fft is not None
        cells = self._cells
        x = wrap_azimuth(np.asarray(poses, dtype=np.float64)[:, AZIMUTH]) / self.table_step
        i0 = np.floor(x).astype(np.int64)
        frac = x - i0
        mass = np.zeros((n_classes, cells))
        np.add.at(mass, (classes, i0 % cells), weights * (1.0 - frac))
        np.add.at(mass, (classes, (i0 + 1) % cells), weights * frac)
        dens = sfft.irfft(sfft.rfft(mass, axis=1) * self._kernel_fft[None, :], n=cells, axis=1)
        with np.errstate(divide="ignore"):
            return np.maximum(np.log(np.maximum(dens, 0.0)), self._log_floor(n_classes))

    def _interpolate(self, tables: np.ndarray, rows: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """Linear interpolation of ``tables[rows]`` (rows, cells) at 1-D poses (degrees), any shape."""
        assert self.table_step is not None
        cells = tables.shape[1]
        x = wrap_azimuth(np.asarray(poses, dtype=np.float64)) / self.table_step
        i0 = np.floor(x).astype(np.int64)
        frac = x - i0
        i0 %= cells
        flat = tables.reshape(-1)
        base = np.asarray(rows, dtype=np.int64) * cells
        return (1.0 - frac) * flat[base + i0] + frac * flat[base + (i0 + 1) % cells]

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
        poses[:, AZIMUTH] = wrap_azimuth(poses[:, AZIMUTH])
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
        q[:, AZIMUTH] = wrap_azimuth(q[:, AZIMUTH])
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
        sp[:, AZIMUTH] = wrap_azimuth(sp[:, AZIMUTH])
        if self.table_step is not None:
            table = self._table(belief.classes, belief.poses, w, belief.n_classes)
            return ParzenState(belief.n_classes, tree, tw, sc, sp, self._interpolate(table, sc, sp[:, 0]), table)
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
        tables = None
        if self.table_step is not None:
            tables = np.concatenate([s.table for s in states if s.table is not None]).astype(np.float32)
        return ParzenBase(tree, tw, np.stack([s.sample_classes for s in states]),
                          np.stack([s.sample_poses for s in states]),
                          np.stack([s.sample_log_density for s in states]), k, tables)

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
        z = base.sample_poses[None] + sh[:, :, None, :]  # samples z of base_k moved by the shift
        gz = np.broadcast_to(base.sample_classes[None], (c, n, m))
        if base.tables is not None and state.table is not None:
            log_q_y = self._interpolate(base.tables, gy, y[..., 0])
            log_p_z = self._interpolate(state.table, gz, z[..., 0])
        else:
            log_q_y = self._log_density(base.tree, base.tree_weights, y.reshape(-1, d), gy.reshape(-1), k)
            log_p_z = self._log_density(state.tree, state.tree_weights, z.reshape(-1, d), gz.reshape(-1), k)
        kl1 = state.sample_log_density.mean() - log_q_y.reshape(c, n, m).mean(axis=2)
        # KL(theta(base_k) || state): the samples z, evaluated in the state.
        kl2 = base.sample_log_density.mean(axis=1)[None, :] - log_p_z.reshape(c, n, m).mean(axis=2)
        return (kl1 + kl2).reshape(lead + (n,))

    def distance_prepared(self, a: ParzenState, b: ParzenState) -> float:
        """Eq. 29 between two prepared states (symmetric in its arguments by construction)."""
        k = a.n_classes
        if a.table is not None and b.table is not None:
            kl_ab = a.sample_log_density.mean() - self._interpolate(b.table, a.sample_classes, a.sample_poses[:, 0]).mean()
            kl_ba = b.sample_log_density.mean() - self._interpolate(a.table, b.sample_classes, b.sample_poses[:, 0]).mean()
            return float(kl_ab + kl_ba)
        kl_ab = a.sample_log_density.mean() - self._log_density(
            b.tree, b.tree_weights, a.sample_poses, a.sample_classes, k).mean()
        kl_ba = b.sample_log_density.mean() - self._log_density(
            a.tree, a.tree_weights, b.sample_poses, b.sample_classes, k).mean()
        return float(kl_ab + kl_ba)

    def distance(self, a: Belief, b: Belief, rng: np.random.Generator | None = None) -> float:
        """Eq. 29 between two beliefs; ``rng`` seeds the Monte Carlo samples (default seed 0)."""
        rng = np.random.default_rng(0) if rng is None else rng
        return self.distance_prepared(self.prepare(a, rng), self.prepare(b, rng))

    def prepare_pairs(self, experience: ExperienceBase, seed: int = 0) -> ParzenPairs:
        """The stored states' Parzen densities and Monte Carlo samples (drawn in order from one generator
        seeded with ``seed``), cached in ``experience`` per backend setting."""
        key = ("faithful", self.bandwidth, self.n_mc, self.floor_ratio, seed, self.table_step)

        def build(e: ExperienceBase) -> ParzenPairs:
            rng = np.random.default_rng(seed)
            bel = e.beliefs()
            return ParzenPairs(self, self.prepare_base([self.prepare(b, rng) for b in bel], bel), e.actions)

        return experience.prepared(key, build)


@dataclass
class ParzenPairs:
    """An experience base prepared for the faithful backend, with the stored moves (N, D)."""

    backend: FaithfulEKL
    base: ParzenBase
    actions: np.ndarray

    @property
    def size(self) -> int:
        return self.base.size

    def query(self, belief: Belief, rng: np.random.Generator) -> ParzenQuery:
        """``belief``'s Parzen density and its Monte Carlo samples, drawn from ``rng``."""
        return ParzenQuery(self, self.backend.prepare(belief, rng))


class ParzenQuery(PairDistances):
    """One prepared state against the stored states (:meth:`FaithfulEKL.shifted_distances`)."""

    def __init__(self, pairs: ParzenPairs, state: ParzenState) -> None:
        self.pairs = pairs
        self.state = state
        self.actions = pairs.actions

    def at_shifts(self, shifts: np.ndarray) -> np.ndarray:
        return self.pairs.backend.shifted_distances(self.state, self.pairs.base, shifts)

    def on_grid(self, lo: np.ndarray, hi: np.ndarray, stride: int) -> tuple[np.ndarray, np.ndarray]:
        """The action grid's moves evaluated in batches of ``_GRID_BATCH`` moves."""
        cand = grid_moves(self.pairs.backend.grid, lo, hi, stride)
        return cand, np.concatenate([self.at_moves(cand[i:i + _GRID_BATCH]) for i in range(0, len(cand), _GRID_BATCH)])
