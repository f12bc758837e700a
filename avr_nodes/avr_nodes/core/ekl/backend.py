"""The one interface of the EKL backends (paper 5.2.1-5.2.2, Eq. 24-30) and what they share.

A backend (:class:`EKLBackend`) prepares the stored states of an experience base once
(:meth:`EKLBackend.prepare_pairs` -> :class:`StoredPairs`, cached in the base); a query prepares one state
``s`` against them (:meth:`StoredPairs.query` -> :class:`PairDistances`), which then gives Eq. 29's distance
to every stored pair for any move. By Eq. 24-26 (``theta(s, a)(c, phi) = s(c, phi - a)``, Jacobian 1)
``d(theta(s, a), theta(s_k, a_k)) = d(s, theta(s_k, a_k - a))``: the distance depends on the shift
``a_k - a`` only (:meth:`PairDistances.at_shifts`, :meth:`PairDistances.at_moves`).
:meth:`PairDistances.on_grid` gives the distances for every move of the backend's action grid within the
bounds at once (the fast backend reads them off its FFT profiles; the faithful one evaluates them in
batches). Nothing here imports rclpy.
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import Protocol, runtime_checkable

import numpy as np

from ..angles import AZIMUTH, wrap_azimuth, wrap_move
from ..experience import ExperienceBase
from ..grid import PoseGrid
from ..types import Belief, PoseSpace

__all__ = ["EKL_BACKENDS", "EKLBackend", "PairDistances", "StoredPairs", "check_positive", "default_bandwidth",
           "grid_moves", "pose_volume", "theta"]

EKL_BACKENDS = ("fast", "faithful")


def theta(belief: Belief, action: np.ndarray) -> Belief:
    """Eq. 24-26: the state shifted by a move. Azimuth is wrapped; elevation is shifted linearly."""
    a = belief.space.check_action(action)
    out = belief.copy()
    out.poses = out.poses + a[None, :]
    out.poses[:, AZIMUTH] = wrap_azimuth(out.poses[:, AZIMUTH])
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


def check_positive(name: str, value: float) -> float:
    """``value`` as a float; ValueError naming ``name`` unless it is finite and > 0."""
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def elevation_cells(grid: PoseGrid, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """2-D: the whole elevation cells of moves within ``[lo[1], hi[1]]`` (at least cell 0)."""
    cells = np.arange(math.ceil(lo[1] / grid.elevation_step - 1e-9), math.floor(hi[1] / grid.elevation_step + 1e-9) + 1)
    return cells if cells.size else np.array([0])


def grid_moves(grid: PoseGrid, lo: np.ndarray, hi: np.ndarray, stride: int) -> np.ndarray:
    """The moves of the action grid (J, D): azimuth moves of whole cells (every ``stride``-th, 1-D), in
    (-180, 180]; 2-D: times every elevation move of whole cells within the bounds."""
    az_moves = wrap_move(np.arange(grid.n_az)[:, None] * grid.azimuth_step)[:, 0]
    if grid.dims == 1:
        return az_moves[::stride, None]
    aa, ee = np.meshgrid(az_moves, elevation_cells(grid, lo, hi) * grid.elevation_step, indexing="ij")
    return np.column_stack([aa.ravel(), ee.ravel()])


class PairDistances(ABC):
    """Eq. 29 between one prepared state ``s`` and every stored state ``s_k`` (N of them) of a base."""

    #: the stored moves a_k, (N, D)
    actions: np.ndarray

    @abstractmethod
    def at_shifts(self, shifts: np.ndarray) -> np.ndarray:
        """``d(s, theta(s_k, shift_k))`` for shifts (..., N, D) degrees: (..., N)."""

    def at_moves(self, moves: np.ndarray) -> np.ndarray:
        """``d(theta(s, a_c), theta(s_k, a_k)) = d(s, theta(s_k, a_k - a_c))`` for candidate moves (C, D): (C, N)."""
        return self.at_shifts(self.actions[None, :, :] - moves[:, None, :])

    @abstractmethod
    def on_grid(self, lo: np.ndarray, hi: np.ndarray, stride: int) -> tuple[np.ndarray, np.ndarray]:
        """Every move of the action grid within the bounds (``grid_moves``) and its distances: ((J, D), (J, N))."""


@runtime_checkable
class StoredPairs(Protocol):
    """The stored states of an experience base, prepared by one backend."""

    @property
    def size(self) -> int: ...

    def query(self, belief: Belief, rng: np.random.Generator) -> PairDistances: ...


@runtime_checkable
class EKLBackend(Protocol):
    """An EKL implementation (``fast`` or ``faithful``): the distance of Eq. 29 between states."""

    name: str
    space: PoseSpace
    bandwidth: float
    grid: PoseGrid  # the action grid (fast: also the grid of the gridded densities)

    def prepare_pairs(self, experience: ExperienceBase, seed: int) -> StoredPairs:
        """The stored states prepared for queries (cached in ``experience``); ``seed``: Monte Carlo draws."""
        ...

    def distance(self, a: Belief, b: Belief, rng: np.random.Generator | None = None) -> float:
        """Eq. 29 between two beliefs (no shift)."""
        ...
