"""The learned viewpoint policy (paper 5.2, Eq. 21-23, 31): maximise the kernel-weighted Q approximation.

Q-hat (Eq. 22, kernel Eq. 31 of width D) over continuous moves, from the distances of an EKL backend
(``core.ekl``, one interface for both) between the moved state and every stored (state, move) pair.

Search: ``search="grid"`` (the default with ``ekl="fast"``) evaluates Q-hat on the whole action grid at once
(the fast backend reads the distances off its FFT profiles); ``"random"`` (the default with
``ekl="faithful"``) runs an adaptive random search (uniform candidates, then Gaussian candidates around the
best with a halving spread). The argmax's exact and near ties (within 1e-9) are broken with the policy's
rng (``pick_best``). Then a refinement: ``refine="subgrid"`` (the 1-D fast default) evaluates Q-hat on a
``subgrid_step`` (0.1 degree) sub-grid within +-1 grid cell at once; ``"nelder-mead"`` (otherwise) runs
scipy.optimize.minimize. The kernel-weighted mean is computed in log space.

``prior_weight`` (default 0: the paper's Eq. 22 exactly) adds one pessimistic pseudo-pair of that kernel
weight with the smallest stored Q: ``(sum K Q + w0 Q_min) / (sum K + w0)``. Without it the normalised kernel
extrapolates: a move that no stored pair is near still takes the Q of the nearest far-away pair (often a
late, already certain state with a high Q), so unexplored moves win; measured on the cups scenario
(class-certainty reward, D = 3): 7.2 views / 52 % correct without, 2.05 views / 100 % with w0 = 0.01. That
extrapolation came from the EKL's Parzen window (``bandwidth``) at the 1-degree particle spacing; with the
cups' 30-degree window (config/cups.yaml, docs/policy.md) Eq. 22 alone does as well and the cups ship w0 = 0.

**The price of motion** (beyond the paper): with ``travel_cost_per_rad`` lambda > 0 the rewards of
training carry ``- lambda x travel`` of each move (``core.rewards``). Eq. 22 compares the *moved* states
theta(s, a) only, so a stored pair reached by a long move and one reached by a short move look alike, and the
cost of the move itself, part of each stored Q, averages out instead of steering the choice (measured on
figures_cost: the learned policy travelled as much as cost-blind information gain at every lambda, and lost
rate as lambda grew). The policy therefore takes each stored move's own price out of its Q (``Q_k + lambda x
travel_k``, ``ExperienceBase.travel``) and puts the price of the candidate move back in:
``Q-hat(s, a) - lambda x T(s, a)``, with T the expected travel of ``travel`` (``core.travel.ExpectedTravel``
from the belief's pose estimate, as ``info_gain_cost``). The prices of later moves stay in the stored returns
(gamma > 0): they belong to the state reached. T is evaluated only for the candidates that can still win
(Q-hat above the best Q-hat minus the best's price; the price is never negative), then in the refinement.
A price also exposes what Eq. 22 cannot see: whether the view a move leads to was already taken. The moved state
of a (near) zero move is the current belief, which looks like the stored post-move states of long moves, so a
(near) zero move inherits their returns, and with a price it costs nothing: the policy stays, the evidence
stops growing, and the episode ends undecided (measured on figures_cost, ``docs/policy.md``). ``min_move_deg``
(default 0: every move) therefore leaves out the moves shorter than it (the Euclidean length of the move in
degrees), so a priced policy still looks somewhere new.

**A kernel over the move too** (``action_width_deg`` w > 0, beyond the paper; default 0: Eq. 22 exactly): each
stored pair's kernel weight is multiplied by ``exp(-(|a - a_k| / w)^2)`` (the azimuth difference wrapped), so
Q-hat(s, a) averages the pairs whose moved state is like theta(s, a) *and* whose move was like a: the value of a
short move then comes from the stored short moves (which added little evidence), not from long ones that led to
a similar moved state. The regression becomes one over (theta(s, a), a) instead of theta(s, a) alone.

**Within the allowed moves** (``select(..., allowed=MoveSet)``, the moves whose target view is reachable,
``core.views``): the search runs in the set's bounding box and keeps only the set's moves: the grid's candidates
outside the set are left out (when none is inside, e.g. a set narrower than a grid cell, the grid's moves projected
into the set are evaluated instead), the random search draws its first candidates from the set and projects the
later ones into it, the sub-grid refinement keeps its points in the set, and a Nelder-Mead result outside it is
projected into it (``MoveSet.project``) and evaluated there. The fallback's random move is drawn from the set too.
Without a set (None) every step is the one above, with the same random draws.

**Fallback**: when no stored pair is near (the largest kernel weight over all candidate actions is below
``min_weight``), Q-hat is 0/0 in the paper's formula; the policy then makes a uniform random move (the
training distribution), logs it at INFO level and counts it in ``n_fallbacks``.

:meth:`KernelQPolicy.explain` returns what a decision is made of (:class:`QDiagnostics`).
"""
from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, fields

import numpy as np
from scipy.optimize import minimize

from ..ekl import EKL_BACKENDS, EKLBackend, PairDistances, StoredPairs, default_bandwidth, make_ekl
from ..experience import ExperienceBase
from ..types import AZIMUTH, Belief, PoseSpace
from .base import (
    MoveSet,
    TravelEstimate,
    action_bounds,
    check_allowed,
    expected_travel,
    first_best,
    move_bounds,
    pick_best,
    wrap_move,
)
from .random import RandomPolicy

__all__ = ["REFINE_METHODS", "SEARCH_METHODS", "KernelQConfig", "KernelQPolicy", "QDiagnostics"]

#: ``moves (C, D) -> lambda x expected travel (C,)``: the price of candidate moves from the current belief
Price = Callable[[np.ndarray], np.ndarray]

log = logging.getLogger(__name__)

REFINE_METHODS = ("auto", "subgrid", "nelder-mead")
SEARCH_METHODS = ("auto", "grid", "random")


@dataclass(frozen=True)
class KernelQConfig:
    """The kernel-Q policy's settings (every field a keyword of ``make_policy("rl", ...)``).

    ``kernel_width``: D of Eq. 31. ``ekl``: the distance backend; ``bandwidth``: its Parzen window (degrees,
    None: ``ekl.default_bandwidth`` of the experience base); ``az_step`` (None: 1 degree in 1-D, 5 in 2-D) and
    ``el_step``: the action grid (and the fast backend's density grid); ``n_mc``, ``base_seed``: the faithful
    backend's Monte Carlo samples and the seed of the stored states' draws; ``parzen_table_step``: the faithful
    backend's tabulated Parzen densities, degrees (1-D; 0: the exact sums; ``core.ekl.faithful``); ``floor_ratio``: the density
    floor; ``single_precision``: the fast backend's complex64 spectra. ``min_weight``: the fallback threshold;
    ``prior_weight``: the pessimistic pseudo-pair (0: Eq. 22 exactly; the one default of it). ``search``,
    ``search_rounds``, ``search_candidates``: the global search; ``refine``, ``subgrid_step``, ``nm_maxfev``:
    the refinement; ``grid_stride``: 1-D grid cells per candidate move. ``min_move_deg``: the shortest move
    considered (0: every move; module doc, "The price of motion"). ``action_width_deg``: the width of a kernel
    over the move, degrees (0: none, Eq. 22; module doc, "A kernel over the move too"). ``distance_scale``: the EKL distances
    are multiplied by it before the kernel (a normalisation of the distance scale, i.e. Eq. 31 with D /
    distance_scale; 1: none; docs/policy.md).
    """

    kernel_width: float = 10.0
    ekl: str = "fast"
    bandwidth: float | None = None
    az_step: float | None = None
    el_step: float = 5.0
    n_mc: int = 64
    parzen_table_step: float = 0.0
    floor_ratio: float = 1e-4
    distance_scale: float = 1.0
    min_weight: float = 1e-12
    search: str = "auto"
    search_rounds: int = 3
    search_candidates: int = 16
    nm_maxfev: int = 40
    base_seed: int = 0
    prior_weight: float = 0.0
    min_move_deg: float = 0.0
    action_width_deg: float = 0.0
    refine: str = "auto"
    subgrid_step: float = 0.1
    grid_stride: int = 1
    single_precision: bool = True

    def __post_init__(self) -> None:
        if not (np.isfinite(self.kernel_width) and self.kernel_width > 0):
            raise ValueError(f"kernel_width (D of Eq. 31) must be > 0, got {self.kernel_width}")
        if self.ekl not in EKL_BACKENDS:
            raise ValueError(f"unknown EKL backend {self.ekl!r}; known: {', '.join(EKL_BACKENDS)}")
        if not (np.isfinite(self.prior_weight) and self.prior_weight >= 0):
            raise ValueError(f"prior_weight must be >= 0 (0: the paper's Eq. 22), got {self.prior_weight}")
        if not (np.isfinite(self.distance_scale) and self.distance_scale > 0):
            raise ValueError(f"distance_scale must be a finite number > 0 (1: no normalisation), got {self.distance_scale}")
        if self.search not in SEARCH_METHODS:
            raise ValueError(f"search must be one of {SEARCH_METHODS}, got {self.search!r}")
        if self.refine not in REFINE_METHODS:
            raise ValueError(f"refine must be one of {REFINE_METHODS}, got {self.refine!r}")
        if self.refine == "subgrid" and self.ekl != "fast":
            raise ValueError('refine="subgrid" needs ekl="fast" (the faithful backend refines with Nelder-Mead)')
        if not (np.isfinite(self.subgrid_step) and self.subgrid_step > 0):
            raise ValueError(f"subgrid_step (degrees) must be > 0, got {self.subgrid_step}")
        if not (np.isfinite(self.min_move_deg) and 0 <= self.min_move_deg < 180):
            raise ValueError(f"min_move_deg must be in [0, 180) degrees, got {self.min_move_deg}")
        if not (np.isfinite(self.action_width_deg) and self.action_width_deg >= 0):
            raise ValueError(f"action_width_deg must be a finite number >= 0 degrees (0: no kernel over the move), "
                             f"got {self.action_width_deg}")
        if not (np.isfinite(self.parzen_table_step) and self.parzen_table_step >= 0):
            raise ValueError(f"parzen_table_step must be a finite number >= 0 degrees (0: exact Parzen sums), "
                             f"got {self.parzen_table_step}")
        if self.parzen_table_step > 0 and self.ekl != "faithful":
            raise ValueError('parzen_table_step is a setting of ekl="faithful" (the fast backend grids its densities '
                             "with az_step)")
        if int(self.grid_stride) < 1 or int(self.grid_stride) != self.grid_stride:
            raise ValueError(f"grid_stride must be an integer >= 1 (EKL grid cells per candidate move), "
                             f"got {self.grid_stride}")

    @classmethod
    def from_knobs(cls, **knobs: object) -> KernelQConfig:
        """The config from keyword knobs; TypeError naming any unknown one."""
        known = [f.name for f in fields(cls)]
        unknown = sorted(set(knobs) - set(known))
        if unknown:
            raise TypeError(f"unknown kernel-Q policy setting(s) {unknown}; known: {', '.join(known)}")
        return cls(**knobs)  # type: ignore[arg-type]


@dataclass(frozen=True)
class QDiagnostics:
    """What a kernel-Q decision is made of, for candidate moves (C, D) against the N stored pairs:
    ``q_hat`` (C,) (Eq. 22), ``max_weight`` (C,) the largest kernel weight, ``distances`` (C, N) the EKL
    distances of Eq. 29 between the moved state and the moved stored states, ``weights`` (C, N) the kernel
    weights ``exp(-(d / D)^2)`` (Eq. 31)."""

    moves: np.ndarray
    q_hat: np.ndarray
    max_weight: np.ndarray
    distances: np.ndarray
    weights: np.ndarray


class KernelQPolicy:
    """Eq. 22-23: maximise the kernel-weighted Q approximation over continuous moves (module docstring)."""

    name = "rl"

    def __init__(self, experience: ExperienceBase, config: KernelQConfig | None = None,
                 travel: TravelEstimate | None = None, travel_cost_per_rad: float = 0.0) -> None:
        if experience.size == 0:
            raise ValueError("KernelQPolicy needs a non-empty experience base")
        lam = float(travel_cost_per_rad)
        if not (np.isfinite(lam) and lam >= 0):
            raise ValueError(f"travel_cost_per_rad must be >= 0 (reward per radian of joint travel), got {lam}")
        if lam > 0 and travel is None:
            raise ValueError("a kernel-Q policy with travel_cost_per_rad > 0 needs a travel estimate (travel=...: "
                             "core.travel.ExpectedTravel of the scenario's arm)")
        if lam > 0 and experience.travel is None:
            raise ValueError("the experience base does not record its moves' travel (trained without an arm, or "
                             "by a version without its travel_rad array), but the policy prices travel "
                             f"(travel_cost_per_rad {lam:g}): retrain the base with the scenario's arm")
        self.travel = travel
        self.travel_cost_per_rad = lam
        cfg = KernelQConfig() if config is None else config
        self.config = cfg
        self.experience = experience
        self.space: PoseSpace = experience.space
        self.kernel_width = float(cfg.kernel_width)
        # Eq. 31 on the normalised distance d * distance_scale: the same as a kernel of width D / distance_scale
        self._kernel_scale = float(cfg.kernel_width) / float(cfg.distance_scale)
        self.action_width = float(cfg.action_width_deg)
        self.ekl_name = cfg.ekl
        self.bandwidth = float(cfg.bandwidth) if cfg.bandwidth is not None else default_bandwidth(
            self.space, experience.n_particles, len(experience.class_names))
        az_step = cfg.az_step if cfg.az_step is not None else (1.0 if self.space.dims == 1 else 5.0)
        self.min_weight = float(cfg.min_weight)
        self.prior_weight = float(cfg.prior_weight)
        # the stored returns without their own move's price (module doc); lambda = 0: Eq. 22's Q as stored
        self._q = experience.q if lam == 0 or experience.travel is None else experience.q + lam * experience.travel
        self.prior_q = float(np.min(self._q))
        fast = cfg.ekl == "fast"
        self.refine = cfg.refine if cfg.refine != "auto" else (
            "subgrid" if (fast and self.space.dims == 1) else "nelder-mead")
        self.search = cfg.search if cfg.search != "auto" else ("grid" if fast else "random")
        self.subgrid_step = float(cfg.subgrid_step)
        self.grid_stride = int(cfg.grid_stride)
        self.n_fallbacks = 0
        self._fallback = RandomPolicy()
        self.backend: EKLBackend = make_ekl(cfg.ekl, self.space, self.bandwidth, az_step=az_step, el_step=cfg.el_step,
                                            n_mc=cfg.n_mc, floor_ratio=cfg.floor_ratio,
                                            single_precision=cfg.single_precision,
                                            parzen_table_step=cfg.parzen_table_step or None)
        self.pairs: StoredPairs = self.backend.prepare_pairs(experience, int(cfg.base_seed))

    # ------------------------------------------------------------------------------ Q approximation

    def _action_log_kernel(self, moves: np.ndarray) -> np.ndarray | None:
        """``-(|a_c - a_k| / w)^2`` (C, N) for candidate moves (C, D) against the stored moves; None without a kernel
        over the move (``action_width_deg`` 0)."""
        if self.action_width <= 0:
            return None
        diff = wrap_move(np.asarray(moves, dtype=np.float64)[:, None, :] - self.experience.actions[None, :, :])
        return -np.einsum("cnd,cnd->cn", diff, diff) / self.action_width ** 2

    def _log_kernel(self, dist: np.ndarray, moves: np.ndarray) -> np.ndarray:
        lk = -(dist / self._kernel_scale) ** 2
        la = self._action_log_kernel(moves)
        return lk if la is None else lk + la

    def _q_hat(self, dist: np.ndarray, moves: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Eq. 22 for the distances (C, N) of candidate moves (C, D): Q-hat (C,) and the largest kernel weight (C,)."""
        lk = self._log_kernel(dist, moves)
        top = lk.max(axis=-1, keepdims=True)
        if self.prior_weight > 0:
            w = np.exp(lk)
            q = ((w * self._q).sum(axis=-1) + self.prior_weight * self.prior_q) / (w.sum(axis=-1) + self.prior_weight)
            return q, np.exp(top[..., 0])
        w = np.exp(lk - top)
        q = (w * self._q).sum(axis=-1) / w.sum(axis=-1)
        return q, np.exp(top[..., 0])

    def _grid_q_hat(self, dist: np.ndarray, moves: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Eq. 22 on the action grid's distances (J, N) of its moves (J, D), overwritten in place by the kernel
        weights: (Q-hat (J,), the largest kernel weight (J,), the weights (J, N)). No stored pair within reach:
        Q-hat -inf."""
        # w = exp(-(dist / D)^2), in place (dist is a fresh array)
        w = np.divide(dist, self._kernel_scale, out=dist)
        np.square(w, out=w)
        np.negative(w, out=w)
        la = self._action_log_kernel(moves)
        if la is not None:
            w += la.astype(w.dtype)
        np.exp(w, out=w)
        total = w.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            # einsum, not a BLAS product: OpenBLAS worker threads spinning after the call slow the
            # rest of the decision down several-fold on a busy 2-core machine
            num = np.einsum("jn,n->j", w, self._q.astype(w.dtype))
            if self.prior_weight > 0:
                q = (num + self.prior_weight * self.prior_q) / (total + self.prior_weight)
            else:
                q = np.where(total > 0, num / total, -np.inf)
        return q, w.max(axis=1), w

    def query(self, belief: Belief, rng: np.random.Generator) -> PairDistances:
        """The belief prepared against the stored pairs (the faithful backend draws its MC samples from ``rng``)."""
        belief.validate()
        if tuple(belief.class_names) != tuple(self.experience.class_names) or belief.space != self.space:
            raise ValueError(f"belief over classes {belief.class_names} in {belief.space} does not match the experience "
                             f"base ({self.experience.class_names} in {self.space}); use the scenario's own base")
        return self.pairs.query(belief, rng)

    def q_hat(self, belief: Belief, actions: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """Q-hat(s, a) for candidate moves (C, D); the faithful backend draws its MC samples from ``rng``."""
        actions = np.asarray(actions, dtype=np.float64).reshape(-1, self.space.dims)
        return self._q_hat(self.query(belief, rng or np.random.default_rng(0)).at_moves(actions), actions)[0]

    def explain(self, belief: Belief, moves: np.ndarray | None = None,
                rng: np.random.Generator | None = None) -> QDiagnostics:
        """The decision's ingredients (:class:`QDiagnostics`) at ``moves`` (C, D), or, with ``moves=None``, at every
        move of the action grid within the bounds (the values ``select`` compares first with ``search="grid"``)."""
        query = self.query(belief, rng or np.random.default_rng(0))
        if moves is None:
            lo, hi = action_bounds(belief)
            cand, dist = query.on_grid(lo, hi, self.grid_stride)
            kept = dist.copy()
            q, wmax, w = self._grid_q_hat(dist, cand)
            return QDiagnostics(cand, q, wmax, kept, w)
        cand = np.asarray(moves, dtype=np.float64).reshape(-1, self.space.dims)
        dist = query.at_moves(cand)
        q, wmax = self._q_hat(dist, cand)
        return QDiagnostics(cand, q, wmax, dist, np.exp(self._log_kernel(dist, cand)))

    # ---------------------------------------------------------------------------------- selection

    def _refine_subgrid(self, query: PairDistances, start: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                        scale: np.ndarray, price: Price | None = None,
                        allowed: MoveSet | None = None) -> tuple[np.ndarray, float]:
        """Q-hat at every point of a sub-grid of ``subgrid_step`` degrees within +-1 grid cell of ``start``
        (one vectorised evaluation; only the points in ``allowed`` when given); the best point (the centre first:
        it wins near-ties)."""
        axes = []
        for i in range(start.size):
            half = int(round(float(scale[i]) / self.subgrid_step))
            k = np.arange(-half, half + 1)
            off = np.concatenate([[0], k[k != 0]]) * self.subgrid_step
            axes.append(off)
        grids = np.meshgrid(*axes, indexing="ij")
        cands = start[None, :] + np.column_stack([gr.ravel() for gr in grids])
        inside = np.all((cands >= lo - 1e-12) & (cands <= hi + 1e-12), axis=1)
        if allowed is not None:
            inside &= allowed.contains(cands)
            inside[0] = True  # the centre: an allowed candidate of the search
        cands = cands[inside]
        q = self._q_hat(query.at_moves(cands), cands)[0]
        if price is not None:
            q = q - price(cands)
        j = first_best(q)
        return cands[j].copy(), float(q[j])

    def _refine(self, query: PairDistances, start: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                scale: np.ndarray, price: Price | None = None,
                allowed: MoveSet | None = None) -> tuple[np.ndarray, float]:
        """Nelder-Mead from ``start`` within the bounds; a result outside ``allowed`` is projected into it and
        evaluated there."""
        def objective(x: np.ndarray) -> float:
            q = float(self._q_hat(query.at_moves(x[None, :]), x[None, :])[0][0])
            return -(q - float(price(x[None, :])[0]) if price is not None else q)

        simplex = [start]
        for i in range(start.size):
            v = start.copy()
            v[i] = np.clip(v[i] + scale[i], lo[i], hi[i]) if start[i] + scale[i] <= hi[i] else start[i] - scale[i]
            simplex.append(v)
        res = minimize(objective, start, method="Nelder-Mead", bounds=list(zip(lo, hi)),
                       options={"initial_simplex": np.array(simplex), "maxfev": int(self.config.nm_maxfev),
                                "xatol": 0.1, "fatol": 1e-7})
        x = np.asarray(res.x, dtype=np.float64)
        if allowed is not None and not bool(allowed.contains(x)[0]):
            x = allowed.project(x)
            return x, -objective(x)
        return x, -float(res.fun)

    def _within(self, query: PairDistances, cand: np.ndarray, q: np.ndarray, wmax: np.ndarray,
                allowed: MoveSet) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The grid candidates in ``allowed`` with their Q-hat and largest kernel weight; when none is, the grid's
        moves projected into the set (distinct ones), evaluated."""
        inside = allowed.contains(cand)
        if inside.any():
            return cand[inside], q[inside], wmax[inside]
        moved = np.unique(allowed.project(cand), axis=0)
        q2, w2 = self._q_hat(query.at_moves(moved), moved)
        return moved, q2, w2

    def select(self, belief: Belief, rng: np.random.Generator, allowed: MoveSet | None = None) -> np.ndarray:
        allowed = check_allowed(belief, allowed)
        lo, hi = move_bounds(belief, allowed)
        query = self.query(belief, rng)
        if self.search == "grid":
            cand, dist = query.on_grid(lo, hi, self.grid_stride)
            q, wmax, _ = self._grid_q_hat(dist, cand)
            scale = self.backend.grid.steps * (self.grid_stride if self.space.dims == 1 else 1)
            if allowed is not None:
                cand, q, wmax = self._within(query, cand, q, wmax, allowed)
        else:
            cand, q, wmax = self._random_search(query, lo, hi, rng, allowed)
            scale = np.maximum((hi - lo) / 64.0, 0.5)
        if float(wmax.max()) < self.min_weight:
            self.n_fallbacks += 1
            log.info("kernel-Q policy: no stored state within reach (max kernel weight %.3g < %.3g); "
                     "falling back to a random move", float(wmax.max()), self.min_weight)
            return self._fallback.select(belief, rng, allowed)
        # ties: within 1e-9 of the best; the 1-D single-precision grid Q-hat (float32 sums over the stored
        # pairs) is good to a few 1e-7, so there ties are values within 1e-6 (2-D keeps 1e-9, its rule before)
        one_d_single = self.space.dims == 1 and q.dtype != np.float64
        price = self._price(belief) if self.travel_cost_per_rad > 0 else None
        short = self._too_short(cand)
        if short is not None:
            q = np.where(short, -np.inf, q)
        if price is not None:
            q = self._net_of_price(cand, q, price)
        best = pick_best(q, rng, rel_tol=1e-6 if one_d_single else 1e-9)
        refine = self._refine_subgrid if self.refine == "subgrid" else self._refine
        x, qx = refine(query, cand[best].copy(), lo, hi, scale, price, allowed)
        refined_short = self._too_short(x[None, :])
        if qx < q[best] or (refined_short is not None and bool(refined_short[0])):
            x = cand[best]
        return wrap_move(x)

    def _too_short(self, moves: np.ndarray) -> np.ndarray | None:
        """Per move: shorter than ``min_move_deg`` (None: no minimum)."""
        if self.config.min_move_deg <= 0:
            return None
        return np.asarray(np.linalg.norm(np.asarray(moves, dtype=np.float64), axis=-1) < self.config.min_move_deg)

    def _price(self, belief: Belief) -> Price:
        """lambda x the expected travel of moves (C, D) from this belief (module doc, "The price of motion")."""
        assert self.travel is not None
        travel, lam = self.travel, self.travel_cost_per_rad
        return lambda moves: lam * expected_travel(travel, belief, moves)

    @staticmethod
    def _net_of_price(cand: np.ndarray, q: np.ndarray, price: Price) -> np.ndarray:
        """Q-hat minus the price for every candidate that can still win; -inf for the others (a price is >= 0,
        so a candidate below the best Q-hat minus the best's price cannot beat the best)."""
        q = np.asarray(q, dtype=np.float64)
        finite = np.isfinite(q)
        if not finite.any():
            return q
        b = int(np.argmax(np.where(finite, q, -np.inf)))
        need = finite & (q >= q[b] - float(price(cand[b:b + 1])[0]))
        net = np.full(q.shape, -np.inf)
        net[need] = q[need] - price(cand[need])
        return net

    def _random_search(self, query: PairDistances, lo: np.ndarray, hi: np.ndarray, rng: np.random.Generator,
                       allowed: MoveSet | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Adaptive random search: uniform candidates, then Gaussian around the best, spread halving (with
        ``allowed``: the first candidates drawn from the set, the later ones projected into it)."""
        d = self.space.dims
        n_cand = int(self.config.search_candidates)
        spread = (hi - lo) / 4.0
        all_c, all_q, all_w = [], [], []
        best = 0.5 * (lo + hi)
        for r in range(max(1, int(self.config.search_rounds))):
            if r == 0:
                c = lo + (hi - lo) * rng.random((n_cand, d)) if allowed is None else allowed.sample(rng, n_cand)
            else:
                c = best[None, :] + spread * rng.normal(size=(n_cand, d))
                c[:, AZIMUTH] = wrap_move(c)[:, AZIMUTH]
                c = np.clip(c, lo, hi)
                if allowed is not None:
                    c = allowed.project(c)
                spread = spread / 2.0
            q, w = self._q_hat(query.at_moves(c), c)
            all_c.append(c)
            all_q.append(q)
            all_w.append(w)
            cc, qq = np.concatenate(all_c), np.concatenate(all_q)
            best = cc[first_best(qq)]
        return np.concatenate(all_c), np.concatenate(all_q), np.concatenate(all_w)
