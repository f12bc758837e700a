"""Extended Kullback-Leibler distance between states (paper 5.2.1-5.2.2, Eq. 24-30).

A state is a belief (particle set) over (class, pose). Two backends behind one interface
(:class:`~avr_nodes.core.ekl.backend.EKLBackend`):

- ``faithful`` (:mod:`.faithful`) -- the reference, as in the paper: Parzen densities (Eq. 17) and Monte
  Carlo expectations (Eq. 30), seeded.
- ``fast`` (:mod:`.fast`) -- exact on a gridded density, every integer grid shift at once with the FFT.

Both floor the density at ``floor_ratio`` times the uniform density over (class, pose), so the log of an
empty region is finite: EKL stays >= 0 (each term of the symmetric sum is
``(p - q) (log max(p, f) - log max(q, f)) >= 0``) and is 0 only for identical (floored) densities.
The transformation theta (Eq. 24-26) shifts the pose part of a density by the action; see
:mod:`.backend` for how the distance of moved states reduces to a shift of the stored state.

Nothing here imports rclpy.
"""
from __future__ import annotations

from ..types import PoseSpace
from .backend import (
    EKL_BACKENDS,
    EKLBackend,
    PairDistances,
    StoredPairs,
    default_bandwidth,
    grid_moves,
    pose_volume,
    theta,
)
from .faithful import FaithfulEKL, ParzenBase, ParzenPairs, ParzenState
from .fast import FastEKL, FastPairs, GridBase, GridState, grid_mass

__all__ = ["EKL_BACKENDS", "EKLBackend", "FaithfulEKL", "FastEKL", "FastPairs", "GridBase", "GridState",
           "PairDistances", "ParzenBase", "ParzenPairs", "ParzenState", "StoredPairs", "default_bandwidth",
           "grid_mass", "grid_moves", "make_ekl", "pose_volume", "theta"]


def make_ekl(name: str, space: PoseSpace, bandwidth: float, az_step: float = 1.0, el_step: float = 5.0,
             n_mc: int = 64, floor_ratio: float = 1e-4, single_precision: bool | None = None,
             parzen_table_step: float | None = None) -> EKLBackend:
    """The EKL backend by name: ``fast`` or ``faithful``. ``az_step``/``el_step``: the grid (fast: of the
    densities and the moves; faithful: of the moves only); ``single_precision`` (fast; default 2-D only);
    ``parzen_table_step`` (faithful, 1-D; None: exact sums): the tabulated Parzen densities of ``FaithfulEKL``."""
    if name == "fast":
        return FastEKL(space, bandwidth, az_step=az_step, el_step=el_step, floor_ratio=floor_ratio,
                       single_precision=single_precision)
    if name == "faithful":
        return FaithfulEKL(space, bandwidth, n_mc=n_mc, floor_ratio=floor_ratio, az_step=az_step, el_step=el_step,
                           table_step=parzen_table_step)
    raise ValueError(f"unknown EKL backend {name!r}; known: {', '.join(EKL_BACKENDS)}")
