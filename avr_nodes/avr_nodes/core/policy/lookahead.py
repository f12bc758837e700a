"""Planning ahead under motion cost: a PFT-DPW Monte Carlo tree search over the particle
belief.

PFT-DPW (particle filter tree with double progressive widening; Sunberg and Kochenderfer 2018) is an
MCTS over *beliefs*: every tree node holds a weighted particle set, so the reward can be a property
of the belief (the information gain) and not only of a hidden state, which POMCP / POMCPOW's state
rewards cannot express. Here:

- **Support.** ``n_support`` particles drawn from the belief by weight (one ``rng.choice``); a node
  holds their log weights and the node's cumulative move ``o`` from the root: the support's poses at
  a node are the root's plus ``o`` (no motion noise inside the tree), so a node costs (N,) floats.
- **Moves (progressive widening).** A node visited ``n`` times holds at most
  ``ceil(widening_k * n ** widening_alpha)`` moves; a new one is drawn uniformly from the allowed
  move set (``core.views.MoveSet.sample``; below the root the set is the root's shifted by
  ``-o``: the allowed *targets* are cell views, which stay where they are when the camera moves, so
  this is exact for ``ViewLimits``) or, without one, within the action bounds at the node's
  elevation (``base.action_bounds``). Moves are picked by UCB1 (``exploration`` in nats). With
  ``root_grid`` (default) the root holds the greedy baselines' candidates
  (``InformationGainPolicy.candidates``: 12 azimuths x 3 elevations, within the allowed moves)
  before the widening adds drawn ones: the short, cheap moves a uniform draw rarely makes are
  always there.
- **Generative model.** When a move is added, ``n_observations`` hypotheses (class, pose) are drawn
  from the node's belief; each predicts the observation ``expected_features`` at the moved pose plus
  Gaussian feature noise (``feature_noise``; None: for the Gibbs likelihood mu / sqrt(F), whose
  expected distance is then Eq. 5's mean mu; else 0, the information-gain baseline's noise-free
  prediction); the children's beliefs are the node's weighted by ``log_likelihood_many`` of those
  observations at the moved support (one batched call). A visit follows the move's children in turn.
  For the Gibbs likelihood on PCA features the log likelihoods are computed at the model views the
  support interpolates between only (``gibbs_pca_log_likelihood_many``; the same values as
  ``log_likelihood_many`` to rounding, tested), not at every model view.
- **Return.** Per move ``H(node) - H(child) - lambda * T(move)``: the class-entropy reduction (nats,
  Eq. 16) minus lambda (``travel_cost_per_rad``, nats per radian, as ``info_gain_cost``) times the
  expected joint travel of the move from the node's viewpoint (``travel``, e.g.
  ``core.travel.ExpectedTravel``, put at the top class's pose estimate plus ``o``), discounted by
  ``discount``. The sum along a path telescopes to the entropy reduction of the whole sequence minus
  its priced travel. A move's value is the mean over its observation children of reward plus the
  child's value, a node's value its best move's and at least 0 (staying put gains and costs
  nothing): a max backup, as in sparse sampling; with a few dozen simulations the mean of the
  sampled returns would be dominated by the poor moves the widening tried.
- **Terminal condition.** The termination rule's certainty (``threshold``, ``core.termination``): a
  node whose top class reaches it ends the simulated episode (value 0 from there); ``depth`` moves
  bound every simulation (the policy does not know how many views are left before ``t_max``).
- **Budget and decision.** ``simulations`` per decision (a count, so the same seed gives the same
  decision on any machine; ``time_budget_s`` > 0 stops earlier when the clock says so, which is not
  reproducible and off by default). The decision is the root move of the highest value (ties: the
  first created).

Every random draw comes from the ``rng`` of ``select``: same seed, same decision. Nothing here
imports rclpy.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from ..angles import ELEVATION, wrap_signed
from ..features import PCAFeatures
from ..fusion import pose_estimates
from ..likelihood import GibbsLikelihood
from ..protocols import BatchedLikelihood, PredictiveObservationModel
from ..types import Belief
from .base import MoveSet, TravelEstimate, check_allowed, first_best, wrap_move
from .info_gain import InformationGainPolicy

__all__ = ["LookaheadConfig", "LookaheadPolicy", "gibbs_pca_log_likelihood_many"]


def gibbs_pca_log_likelihood_many(
    model: GibbsLikelihood, features: np.ndarray, classes: np.ndarray, poses: np.ndarray
) -> np.ndarray:
    """``model.log_likelihood_many`` (Eq. 5 on the Euclidean PCA distance, Eq. 7's interpolation of
    the log likelihood) evaluated only at the neighbouring model views of the M particles: S
    observations (S, F) -> (S, M). For a few hundred particles that is a few hundred views instead
    of the model's every view."""
    idx, w = model.interpolator.weights(poses)  # (M, n)
    table = model.model.features.reshape(model.n_classes, model.model.n_views, -1)
    near = table[np.asarray(classes, dtype=np.int64)[:, None], idx]  # (M, n, F)
    f = np.asarray(features, dtype=np.float64).reshape(len(features), 1, 1, -1)
    vals = model.log_density_of_distance(np.linalg.norm(near[None] - f, axis=-1))  # (S, M, n)
    return np.sum(w[None] * np.where(w[None] > 0, vals, 0.0), axis=-1)


@dataclass(frozen=True)
class LookaheadConfig:
    """The look-ahead's settings (module docstring); ``from_knobs`` checks them."""

    simulations: int = 128
    depth: int = 2
    n_support: int = 256
    n_observations: int = 3
    widening_k: float = 2.0
    widening_alpha: float = 0.5
    exploration: float = 0.3
    discount: float = 1.0
    threshold: float = 0.9
    feature_noise: float | None = None
    time_budget_s: float = 0.0
    root_grid: bool = True

    def __post_init__(self) -> None:
        for nm in ("simulations", "depth", "n_support", "n_observations"):
            v = getattr(self, nm)
            if int(v) != v or int(v) < 1:
                raise ValueError(f"lookahead {nm} must be an integer >= 1, got {v}")
            object.__setattr__(self, nm, int(v))
        checks = (
            ("widening_k", self.widening_k > 0, "> 0"),
            ("widening_alpha", 0 <= self.widening_alpha <= 1, "in [0, 1]"),
            ("exploration", self.exploration >= 0, ">= 0"),
            ("discount", 0 < self.discount <= 1, "in (0, 1]"),
            ("threshold", 0 < self.threshold <= 1, "in (0, 1] (the termination rule's certainty)"),
            ("time_budget_s", self.time_budget_s >= 0, ">= 0 (0: the simulation count alone)"),
        )
        for nm, ok, allowed in checks:
            if not (np.isfinite(getattr(self, nm)) and ok):
                raise ValueError(f"lookahead {nm} must be {allowed}, got {getattr(self, nm)}")
        if self.feature_noise is not None and not (
            np.isfinite(self.feature_noise) and self.feature_noise >= 0
        ):
            raise ValueError(
                "lookahead feature_noise must be >= 0 or None (automatic), "
                f"got {self.feature_noise}"
            )

    @classmethod
    def from_knobs(cls, **knobs: Any) -> LookaheadConfig:
        """The config of keyword settings; an unknown name is a ValueError naming the known ones."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(knobs) - known)
        if unknown:
            raise ValueError(
                f"unknown lookahead setting(s) {', '.join(unknown)}; "
                f"known: {', '.join(sorted(known))}"
            )
        return cls(**knobs)


@dataclass
class _Node:
    """A belief node: the support's log weights (N,), its cumulative move, class entropy and
    certainty."""

    logw: np.ndarray
    offset: np.ndarray
    entropy: float
    certainty: float
    visits: int = 0
    moves: list[np.ndarray] = field(default_factory=list)
    counts: list[int] = field(default_factory=list)
    values: list[float] = field(default_factory=list)  # each move's value (``_simulate``)
    children: list[list[_Node]] = field(default_factory=list)
    rewards: list[np.ndarray] = field(default_factory=list)  # per move: the reward to each child


class LookaheadPolicy:
    """PFT-DPW look-ahead over the particle belief with the price of motion (module docstring).

    ``travel`` None: no travel estimate, ``travel_cost_per_rad`` must be 0 (a cost-blind
    look-ahead).
    """

    name = "lookahead"

    def __init__(
        self,
        observation_model: PredictiveObservationModel,
        travel: TravelEstimate | None = None,
        travel_cost_per_rad: float = 0.0,
        config: LookaheadConfig | None = None,
    ) -> None:
        if not (np.isfinite(travel_cost_per_rad) and travel_cost_per_rad >= 0):
            raise ValueError(
                "travel_cost_per_rad must be >= 0 (nats per radian of travel), "
                f"got {travel_cost_per_rad}"
            )
        if travel is None and travel_cost_per_rad > 0:
            raise ValueError(
                "the look-ahead prices travel (travel_cost_per_rad > 0) but has no travel "
                "estimate: give one (a scenario with an arm, e.g. arm: panda_turntable) or set "
                "travel_cost_per_rad 0"
            )
        self.model = observation_model
        self.travel = travel
        self.travel_cost_per_rad = float(travel_cost_per_rad)
        self.config = LookaheadConfig() if config is None else config
        self.last_simulations = 0  # how many simulations the last decision ran

    # ------------------------------------------------------------------------------ belief pieces
    def _noise(self, n_features: int) -> float:
        if self.config.feature_noise is not None:
            return self.config.feature_noise
        if isinstance(self.model, GibbsLikelihood):
            return self.model.mu / math.sqrt(max(1, n_features))
        return 0.0

    def _class_stats(self, logw: np.ndarray) -> tuple[float, float]:
        """Class entropy (nats) and certainty of a support weighted by ``exp(logw)``
        (normalised)."""
        p = np.bincount(self._cls, weights=np.exp(logw), minlength=self._k)
        p = p / p.sum()
        nz = p[p > 0]
        return float(-(nz * np.log(nz)).sum()), float(p.max())

    def _node(self, logw: np.ndarray, offset: np.ndarray) -> _Node:
        h, c = self._class_stats(logw)
        return _Node(logw, offset, h, c)

    def _loglik(self, feats: np.ndarray, poses: np.ndarray) -> np.ndarray:
        if isinstance(self.model, GibbsLikelihood) and isinstance(
            self.model.extractor, PCAFeatures
        ):
            return gibbs_pca_log_likelihood_many(self.model, feats, self._cls, poses)
        if isinstance(self.model, BatchedLikelihood):
            return np.asarray(
                self.model.log_likelihood_many(feats, self._cls, poses), dtype=np.float64
            )
        return np.stack(
            [
                np.asarray(self.model.log_likelihood(f, self._cls, poses), dtype=np.float64)
                for f in feats
            ]
        )

    # ------------------------------------------------------------------------------ the tree
    def _new_move(self, node: _Node, rng: np.random.Generator) -> np.ndarray:
        if self._allowed is not None:
            m = self._allowed.sample(rng, 1)[0]
            if np.any(node.offset):  # the allowed targets seen from this node's view
                m = m - node.offset
                m[0] = float(wrap_signed(m[0]))
            return m
        u = rng.random(self._dims)
        if self._dims == 1:
            return np.array([-180.0 + 360.0 * u[0]])
        lo, hi = self._el_range
        e = float(np.clip(self._el0 + node.offset[ELEVATION], lo, hi))
        return np.array([-180.0 + 360.0 * u[0], (lo - e) + (hi - lo) * u[1]])

    def _expand(
        self, node: _Node, rng: np.random.Generator, move: np.ndarray | None = None
    ) -> None:
        """Add a new move to ``node`` (drawn, or ``move``): its observations, children and rewards
        (module docstring)."""
        cfg = self.config
        a = wrap_move(self._new_move(node, rng) if move is None else move)
        offset = node.offset + a
        w = np.exp(node.logw - node.logw.max())
        hyp = rng.choice(w.size, size=cfg.n_observations, p=w / w.sum())
        moved = self._space.wrap(self._poses + offset)
        feats = np.asarray(
            self.model.expected_features(self._cls[hyp], moved[hyp]), dtype=np.float64
        )
        sigma = self._noise(int(np.prod(feats.shape[1:])))
        if sigma > 0:
            feats = feats + sigma * rng.standard_normal(feats.shape)
        ll = self._loglik(feats, moved)  # (S, N)
        cost = 0.0
        if self.travel is not None and self.travel_cost_per_rad > 0:
            at = self._pose0 + node.offset
            t = np.asarray(
                self.travel(self._space.wrap(at[None, :])[0], a[None, :]), dtype=np.float64
            )
            cost = self.travel_cost_per_rad * float(t.reshape(-1)[0])
        children, rewards = [], []
        for s in range(cfg.n_observations):
            lw = node.logw + np.where(np.isnan(ll[s]), -np.inf, ll[s])
            if not np.isfinite(lw.max()):
                # an observation no particle explains: the belief stays (core.fusion's rule)
                lw = node.logw
            lw = lw - lw.max()
            lw = lw - math.log(float(np.exp(lw).sum()))
            child = self._node(lw, offset)
            children.append(child)
            rewards.append(node.entropy - child.entropy - cost)
        node.moves.append(a)
        node.counts.append(0)
        node.values.append(float(np.mean(rewards)))
        node.children.append(children)
        node.rewards.append(np.asarray(rewards))

    def _pick(self, node: _Node) -> int:
        cfg = self.config
        unvisited = [i for i, c in enumerate(node.counts) if c == 0]
        if unvisited:
            return unvisited[0]
        n = np.asarray(node.counts, dtype=np.float64)
        ucb = np.asarray(node.values) + cfg.exploration * np.sqrt(math.log(max(node.visits, 1)) / n)
        return first_best(ucb, maximise=True)

    @staticmethod
    def _value(node: _Node) -> float:
        """A node below the root: its best move's value, at least 0 (staying put gains nothing and
        costs nothing; 0 without moves: terminal, at the depth bound or not yet expanded)."""
        return max(0.0, max(node.values)) if node.values else 0.0

    def _simulate(self, node: _Node, depth: int, rng: np.random.Generator) -> None:
        """One simulation from ``node``: widen, pick a move by UCB1, follow its next child, then
        back up the move's value as the mean over its children of reward plus discounted child value
        (a max backup: the moves the search tried and found poor do not pull the value of the node
        above them down)."""
        cfg = self.config
        if depth == 0 or node.certainty >= cfg.threshold:
            return
        node.visits += 1
        drawn = len(node.moves) - (self._n_grid if node is self._root else 0)
        if drawn < math.ceil(cfg.widening_k * node.visits**cfg.widening_alpha):
            self._expand(node, rng)
        i = self._pick(node)
        j = node.counts[i] % cfg.n_observations
        self._simulate(node.children[i][j], depth - 1, rng)
        node.counts[i] += 1
        node.values[i] = float(
            np.mean(
                node.rewards[i]
                + cfg.discount * np.array([self._value(c) for c in node.children[i]])
            )
        )

    def plan(
        self, belief: Belief, rng: np.random.Generator, allowed: MoveSet | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Run the search: the root's moves (A, D), their values (A,) in nats and their visit
        counts (A,)."""
        belief.validate()
        cfg = self.config
        self._allowed = check_allowed(belief, allowed)
        self._space, self._dims, self._k = belief.space, belief.space.dims, belief.n_classes
        w = belief.weights / belief.weights.sum()
        sup = rng.choice(belief.size, size=cfg.n_support, p=w)
        self._cls, self._poses = belief.classes[sup], belief.poses[sup]
        top = int(np.argmax(belief.class_probabilities()))
        self._pose0 = pose_estimates(belief, top)
        if self._dims == 2:
            self._el_range = belief.space.elevation_range
            self._el0 = float(np.dot(w, belief.poses[:, ELEVATION]))
        root = self._node(np.full(cfg.n_support, -math.log(cfg.n_support)), np.zeros(self._dims))
        # the runner asks only when the episode goes on: the root is never terminal
        root.certainty = 0.0
        self._root, self._n_grid = root, 0
        if cfg.root_grid:  # the greedy baselines' candidates first: short moves are among them
            grid = InformationGainPolicy(self.model).candidates(belief, self._allowed)
            for move in grid:
                self._expand(root, rng, move)
            self._n_grid = len(grid)
        start = time.perf_counter()
        n = 0
        while n < cfg.simulations:
            self._simulate(root, cfg.depth, rng)
            n += 1
            if cfg.time_budget_s > 0 and time.perf_counter() - start >= cfg.time_budget_s:
                break
        self.last_simulations = n
        return np.asarray(root.moves), np.asarray(root.values), np.asarray(root.counts)

    def select(
        self, belief: Belief, rng: np.random.Generator, allowed: MoveSet | None = None
    ) -> np.ndarray:
        moves, values, _ = self.plan(belief, rng, allowed)
        return wrap_move(moves[first_best(values, maximise=True)])
