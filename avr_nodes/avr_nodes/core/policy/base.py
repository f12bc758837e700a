"""What every viewpoint-selection policy shares: the interface, the move wrap, the action bounds and the
tie rules.

``Policy.select(belief, rng, allowed=None) -> action`` returns a move ``[d_azimuth]`` or ``[d_azimuth,
d_elevation]`` in degrees; ``d_azimuth`` lies in (-180, 180] (``wrap_move``). ``allowed`` (a ``core.views.MoveSet``,
the moves whose target view is reachable; None: every move) restricts the moves a policy proposes: it then proposes
only moves of the set. With None every policy decides and draws from its generator exactly as without the argument.

Action bounds (2-D): the move keeps the camera in the elevation band *for the belief's pose estimate*:
``d_elevation`` is limited to ``[lo - e, hi - e]`` where ``e`` is the weighted mean elevation of the
particles (the robot commands relative moves; the environment reflects any residual excursion back into
the band).

Ties: ``first_best`` (the first of the near-best values) and ``pick_best`` (one of them, drawn with the
policy's generator only when there is more than one), both within a relative tolerance of the best.
Nothing here imports rclpy.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from ..angles import ELEVATION, wrap_move
from ..fusion import pose_estimates
from ..types import Belief
from ..views import MoveSet

__all__ = ["MoveSet", "Policy", "TravelEstimate", "action_bounds", "best_indices", "check_allowed", "expected_travel",
           "first_best", "move_bounds", "pick_best", "uniform_moves", "wrap_move"]

#: ``(pose_estimate (D,), moves (C, D)) -> expected joint travel (C,)`` in radians (``core.travel.ExpectedTravel``)
TravelEstimate = Callable[[np.ndarray, np.ndarray], np.ndarray]


@runtime_checkable
class Policy(Protocol):
    name: str

    def select(self, belief: Belief, rng: np.random.Generator, allowed: MoveSet | None = None) -> np.ndarray: ...


def action_bounds(belief: Belief) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of a move (see the module docstring for the elevation rule)."""
    if belief.space.dims == 1:
        return np.array([-180.0]), np.array([180.0])
    lo, hi = belief.space.elevation_range
    w = belief.weights / belief.weights.sum()
    e = float(np.clip(np.dot(w, belief.poses[:, ELEVATION]), lo, hi))
    return np.array([-180.0, lo - e]), np.array([180.0, hi - e])


def check_allowed(belief: Belief, allowed: MoveSet | None) -> MoveSet | None:
    """``allowed`` when it fits the belief's pose space (a MoveSet of its dims or None); ValueError otherwise."""
    if allowed is not None and allowed.dims != belief.space.dims:
        raise ValueError(f"the allowed moves are {allowed.dims}-D but the belief's pose space is {belief.space.dims}-D: "
                         "the move set must come from the same scenario's views")
    return allowed


def move_bounds(belief: Belief, allowed: MoveSet | None) -> tuple[np.ndarray, np.ndarray]:
    """The bounds a policy searches within: ``action_bounds`` without a move set, else the set's bounding box
    (``MoveSet.bounds``; the moves in it but outside the set are left out or projected by the policy)."""
    checked = check_allowed(belief, allowed)
    return action_bounds(belief) if checked is None else checked.bounds()


def expected_travel(travel: TravelEstimate, belief: Belief, moves: np.ndarray) -> np.ndarray:
    """The expected joint travel (rad) of each move (C, D) from the belief's pose estimate of its most probable
    class (what a policy that prices motion can know: it sees the belief, not the arm)."""
    m = np.asarray(moves, dtype=np.float64).reshape(-1, belief.space.dims)
    top = int(np.argmax(belief.class_probabilities()))
    return np.asarray(travel(pose_estimates(belief, top), m), dtype=np.float64).reshape(len(m))


def _near_best(values: np.ndarray, maximise: bool, rel_tol: float) -> np.ndarray | None:
    """Mask of the finite values within ``rel_tol`` (relative to max(1, |best|)) of the best one; None when
    no value is finite."""
    v = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(v)
    if not finite.any():
        return None
    best = np.max(v[finite]) if maximise else np.min(v[finite])
    tol = rel_tol * max(1.0, abs(float(best)))
    return finite & ((v >= best - tol) if maximise else (v <= best + tol))


def first_best(values: np.ndarray, maximise: bool = True, rel_tol: float = 1e-9) -> int:
    """Index of the first value within ``rel_tol`` (relative to max(1, |best|)) of the best one.

    Ties and near-ties (last-bit differences, e.g. from another BLAS thread count in a worker process)
    then resolve the same way everywhere: same seed, same decisions.
    """
    ok = _near_best(values, maximise, rel_tol)
    return 0 if ok is None else int(np.argmax(ok))


def best_indices(values: np.ndarray, maximise: bool = True, rel_tol: float = 1e-9) -> np.ndarray:
    """Indices of every value within ``rel_tol`` (relative to max(1, |best|)) of the best one, ascending."""
    ok = _near_best(values, maximise, rel_tol)
    return np.arange(np.asarray(values).size) if ok is None else np.flatnonzero(ok)


def pick_best(values: np.ndarray, rng: np.random.Generator, maximise: bool = True, rel_tol: float = 1e-9) -> int:
    """The best value's index; ties and near-ties (``best_indices``) are broken uniformly with ``rng``.

    The generator is drawn from only when there is more than one candidate, so decisions without ties
    consume no randomness (same seed, same decisions; no tie, the same as ``first_best``).
    """
    idx = best_indices(values, maximise, rel_tol)
    if idx.size == 1:
        return int(idx[0])
    return int(idx[int(rng.integers(idx.size))])


def uniform_moves(belief: Belief, rng: np.random.Generator, n: int, allowed: MoveSet | None = None) -> np.ndarray:
    """``n`` moves drawn uniformly within the action bounds, or from the move set ``allowed`` (``MoveSet.sample``),
    (n, D) (not yet wrapped)."""
    checked = check_allowed(belief, allowed)
    if checked is not None:
        return checked.sample(rng, n)
    lo, hi = action_bounds(belief)
    return lo + (hi - lo) * rng.random((n, belief.space.dims))
