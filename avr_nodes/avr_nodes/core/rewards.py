"""Rewards for the viewpoint-selection learner (paper 5.3), selectable by name.

``make_reward(name, **params)`` returns a callable ``reward(belief, terminal, action=None) -> float``
(larger is better). Names (``REWARDS``):

- ``entropy``: ``r = -H`` (Eq. 33), H the differential entropy (Eq. 35) of the Parzen density of the
  belief, computed exactly on its gridded density (``density.grid_density``): with cell masses m,
  ``H = -sum m log(m / cell_volume)`` (nats; classes counted, pose in degrees). Params:
  ``azimuth_step`` (1.0), ``elevation_step`` (None: like azimuth), ``bandwidth`` (None: Parzen default).
  A uniform belief over k classes x 360 degrees has H = log(360 k), so r = -log(360 k).
- ``entropy_mc``: ``r = -H`` with H by Monte Carlo on the Parzen density (Eq. 36):
  ``-mean log p(y_i)`` over ``n_samples`` (1000) draws y_i from it; ``seed`` (0) or ``rng``.
- ``class_certainty``: the largest class probability (Eq. 37), in [1/k, 1].
- ``inter_class_distance``: best minus second-best class probability, in [0, 1].
- ``end_value``: ``C`` on the terminal state, 0 otherwise (Eq. 32); param ``C`` (> 0, default 1).

Every reward takes ``action_cost`` (default 0): that many reward units per degree of the move
(Euclidean length of the action, azimuth wrapped to (-180, 180]) are subtracted when ``action`` is given,
and ``travel_cost_per_rad`` (lambda, default 0): that many reward units per radian of the move's joint-space
travel as the arm executes it (``core.travel``: sum over the arm joints and the turntable of ``|delta q|``) are
subtracted when ``travel_rad`` is given (the episode gives it when its environment has a travel model). Both
terms apply to every reward above: ``r = r_name - action_cost * |a| - travel_cost_per_rad * travel``.

``Reward.goal`` (``GOAL_REWARDS``): the reward of a reached goal per step, what a training episode that ended at
its terminal state earns for each of its remaining steps up to T_max with ``train_returns: terminal``
(``core.training``): 1 for the certainty rewards (a certain belief stays certain), 0 for the entropy and end-value
rewards (nothing more to gain or lose; the rule as it was).
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .angles import wrap_move
from .density import ParzenDensity, PoseGrid, grid_density
from .types import Belief, PoseSpace

#: a Parzen window sigma in degrees (scalar or per axis), None: ``density.parzen_bandwidth``
Bandwidth = np.ndarray | float | None

__all__ = ["GOAL_REWARDS", "REWARDS", "Reward", "grid_entropy", "make_reward", "mc_entropy"]


def grid_entropy(belief: Belief, grid: PoseGrid | None = None, bandwidth: Bandwidth = None) -> float:
    """Differential entropy (nats) of the belief's Parzen density on a pose grid (Eq. 35)."""
    g = grid if grid is not None else PoseGrid(belief.space, 1.0)
    m = grid_density(belief, g, bandwidth)
    m = m[m > 0]
    return float(-np.sum(m * (np.log(m) - np.log(g.cell_volume))))


def mc_entropy(belief: Belief, n_samples: int, rng: np.random.Generator, bandwidth: Bandwidth = None) -> float:
    """Monte Carlo entropy (nats) of the belief's Parzen density, Eq. 36."""
    dens = ParzenDensity(belief, bandwidth)
    c, p = dens.sample(n_samples, rng)
    return float(-np.mean(dens.logpdf(c, p)))


def _move_length(action: np.ndarray) -> float:
    return float(np.linalg.norm(wrap_move(np.asarray(action, dtype=np.float64).reshape(-1))))


class Reward:
    """A named reward ``(belief, terminal, action=None) -> float`` with its parameters."""

    def __init__(self, name: str, fn: Callable[[Belief, bool], float], params: dict[str, Any],
                 action_cost: float = 0.0, travel_cost_per_rad: float = 0.0) -> None:
        if not (np.isfinite(action_cost) and action_cost >= 0):
            raise ValueError(f"action_cost must be >= 0 (reward per degree of move), got {action_cost}")
        if not (np.isfinite(travel_cost_per_rad) and travel_cost_per_rad >= 0):
            raise ValueError(f"travel_cost_per_rad must be >= 0 (reward per radian of joint travel), got "
                             f"{travel_cost_per_rad}")
        self.travel_cost_per_rad = float(travel_cost_per_rad)
        self.name = name
        self._fn = fn
        self.params = dict(params)
        self.action_cost = float(action_cost)

    def __call__(self, belief: Belief, terminal: bool, action: np.ndarray | None = None,
                 travel_rad: float | None = None) -> float:
        r = float(self._fn(belief, bool(terminal)))
        if action is not None and self.action_cost:
            r -= self.action_cost * _move_length(action)
        if travel_rad is not None and self.travel_cost_per_rad:
            r -= self.travel_cost_per_rad * float(travel_rad)
        return r

    @property
    def goal(self) -> float:
        """The per-step reward of a reached goal (module doc): the terminal returns' value after the terminal view."""
        return GOAL_REWARDS[self.name]

    def config(self) -> dict[str, Any]:
        out = {"name": self.name, **{k: v for k, v in self.params.items() if k != "rng"},
               "action_cost": self.action_cost}
        if self.travel_cost_per_rad:  # left out at 0: the configs of every reward without it stay as they were
            out["travel_cost_per_rad"] = self.travel_cost_per_rad
        return out

    def __repr__(self) -> str:
        return f"Reward({self.config()})"


def _entropy(azimuth_step: float = 1.0, elevation_step: float | None = None, bandwidth: Bandwidth = None
             ) -> Callable[[Belief, bool], float]:
    grids: dict[PoseSpace, PoseGrid] = {}

    def fn(belief: Belief, terminal: bool) -> float:
        if belief.space not in grids:
            grids[belief.space] = PoseGrid(belief.space, azimuth_step, elevation_step)
        return -grid_entropy(belief, grids[belief.space], bandwidth)
    return fn


def _entropy_mc(n_samples: int = 1000, seed: int = 0, rng: np.random.Generator | None = None,
                bandwidth: Bandwidth = None) -> Callable[[Belief, bool], float]:
    if int(n_samples) < 1:
        raise ValueError(f"n_samples must be >= 1, got {n_samples}")
    gen = rng if rng is not None else np.random.default_rng(seed)

    def fn(belief: Belief, terminal: bool) -> float:
        return -mc_entropy(belief, int(n_samples), gen, bandwidth)
    return fn


def _class_certainty() -> Callable[[Belief, bool], float]:
    def fn(belief: Belief, terminal: bool) -> float:
        p = belief.class_probabilities()
        return float(p.max() / p.sum())
    return fn


def _inter_class_distance() -> Callable[[Belief, bool], float]:
    def fn(belief: Belief, terminal: bool) -> float:
        p = np.sort(belief.class_probabilities() / belief.weights.sum())[::-1]
        return float(p[0] - (p[1] if p.size > 1 else 0.0))
    return fn


def _end_value(C: float = 1.0) -> Callable[[Belief, bool], float]:  # noqa: N803 (the paper's name)
    if not (np.isfinite(C) and C > 0):
        raise ValueError(f"end_value needs C > 0 (Eq. 32), got {C}")

    def fn(belief: Belief, terminal: bool) -> float:
        return float(C) if terminal else 0.0
    return fn


#: name -> factory(**params) of the reward function (without action cost)
REWARDS: dict[str, Callable[..., Callable[[Belief, bool], float]]] = {
    "entropy": _entropy,
    "entropy_mc": _entropy_mc,
    "class_certainty": _class_certainty,
    "inter_class_distance": _inter_class_distance,
    "end_value": _end_value,
}
#: name -> the reward of a reached goal per step (module doc, ``Reward.goal``)
GOAL_REWARDS: dict[str, float] = {"entropy": 0.0, "entropy_mc": 0.0, "class_certainty": 1.0,
                                  "inter_class_distance": 1.0, "end_value": 0.0}


def make_reward(name: str, action_cost: float = 0.0, travel_cost_per_rad: float = 0.0, **params: Any) -> Reward:
    """The reward called ``name`` (see the module doc) with its parameters."""
    if name not in REWARDS:
        raise ValueError(f"unknown reward {name!r}; known rewards: {', '.join(sorted(REWARDS))}")
    try:
        fn = REWARDS[name](**params)
    except TypeError as exc:
        raise ValueError(f"bad parameters {sorted(params)} for reward {name!r}: {exc}") from exc
    return Reward(name, fn, params, action_cost, travel_cost_per_rad)
