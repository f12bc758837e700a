"""Viewpoint selection policies (paper 5.2, Eq. 21-23, 31) and two baselines, one interface.

``Policy.select(belief, rng) -> action`` returns a move ``[d_azimuth]`` or ``[d_azimuth, d_elevation]``
in degrees; ``d_azimuth`` lies in (-180, 180].

Action bounds (2-D): the move keeps the camera in the elevation band *for the belief's pose estimate*:
``d_elevation`` is limited to ``[lo - e, hi - e]`` where ``e`` is the weighted mean elevation of the
particles (the robot commands relative moves; the environment reflects any residual excursion back
into the band).

- :class:`KernelQPolicy` (Eq. 22-23, kernel Eq. 31 of width D). ``ekl="fast"``: Q-hat on the whole
  action grid from the distance profiles of :class:`~avr_nodes.core.ekl.FastEKL` (one FFT pass over the
  stored pairs), argmax (exact and near ties, within 1e-9, broken with the policy's rng: ``pick_best``),
  then a refinement on the interpolated profiles: ``refine="subgrid"`` (the 1-D default) evaluates Q-hat
  on a ``subgrid_step`` (0.1 degree) sub-grid within +-1 grid cell at once; ``"nelder-mead"`` (the 2-D
  default, and the former 1-D rule) runs scipy.optimize.minimize.
  ``ekl="faithful"``: Parzen + Monte Carlo distances; adaptive random search (global: uniform
  candidates, then Gaussian candidates around the best with a halving spread) followed by
  Nelder-Mead. The kernel-weighted mean is computed in log space. ``prior_weight`` (default 0: the
  paper's Eq. 22 exactly) adds one pessimistic pseudo-pair of that kernel weight with the smallest stored
  Q: ``(sum K Q + w0 Q_min) / (sum K + w0)``. Without it the normalised kernel extrapolates: a move that
  no stored pair is near still takes the Q of the nearest far-away pair (often a late, already certain
  state with a high Q), so unexplored moves win; measured on the cups scenario (class-certainty reward,
  D = 3): 7.2 views / 52 % correct without, 2.05 views / 100 % with w0 = 0.01. That extrapolation came from
  the EKL's Parzen window (``bandwidth``) at the 1-degree particle spacing; with the cups' 30-degree window
  (config/cups.yaml, docs/policy.md) Eq. 22 alone does as well and the cups ship w0 = 0. **Fallback**: when no stored pair is
  near (the largest kernel weight over all candidate actions is below ``min_weight``), Q-hat is 0/0 in
  the paper's formula; the policy then makes a uniform random move (the training distribution),
  logs it at INFO level and counts it in ``n_fallbacks``.
- :class:`RandomPolicy`: a uniform move within the bounds.
- :class:`InformationGainPolicy`: one-step look-ahead; the move minimising the expected entropy of
  the next class distribution (or of the whole particle distribution, ``target="belief"``), predicting
  the next observation from the observation model's expected features at hypotheses drawn from the
  current belief.
"""
from __future__ import annotations

import logging
import math
from typing import Any, Protocol, runtime_checkable

import numpy as np
from scipy.optimize import minimize

from .ekl import FaithfulEKL, FastEKL, default_bandwidth
from .experience import ExperienceBase
from .types import AZIMUTH, ELEVATION, Belief, PoseSpace

log = logging.getLogger(__name__)

POLICY_NAMES = ("rl", "random", "info_gain")
REFINE_METHODS = ("auto", "subgrid", "nelder-mead")


@runtime_checkable
class Policy(Protocol):
    name: str

    def select(self, belief: Belief, rng: np.random.Generator) -> np.ndarray: ...


def wrap_move(action: np.ndarray) -> np.ndarray:
    """Azimuth component into (-180, 180]."""
    a = np.array(action, dtype=np.float64, copy=True)
    a[..., AZIMUTH] = -np.mod(-a[..., AZIMUTH] + 180.0, 360.0) + 180.0
    return a


def action_bounds(belief: Belief) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of a move (see the module docstring for the elevation rule)."""
    if belief.space.dims == 1:
        return np.array([-180.0]), np.array([180.0])
    lo, hi = belief.space.elevation_range
    w = belief.weights / belief.weights.sum()
    e = float(np.clip(np.dot(w, belief.poses[:, ELEVATION]), lo, hi))
    return np.array([-180.0, lo - e]), np.array([180.0, hi - e])


def first_best(values: np.ndarray, maximise: bool = True, rel_tol: float = 1e-9) -> int:
    """Index of the first value within ``rel_tol`` (relative to max(1, |best|)) of the best one.

    Ties and near-ties (last-bit differences, e.g. from another BLAS thread count in a worker process)
    then resolve the same way everywhere: same seed, same decisions.
    """
    v = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(v)
    if not finite.any():
        return 0
    best = np.max(v[finite]) if maximise else np.min(v[finite])
    tol = rel_tol * max(1.0, abs(float(best)))
    ok = finite & ((v >= best - tol) if maximise else (v <= best + tol))
    return int(np.argmax(ok))


def best_indices(values: np.ndarray, maximise: bool = True, rel_tol: float = 1e-9) -> np.ndarray:
    """Indices of every value within ``rel_tol`` (relative to max(1, |best|)) of the best one, ascending."""
    v = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(v)
    if not finite.any():
        return np.arange(v.size)
    best = np.max(v[finite]) if maximise else np.min(v[finite])
    tol = rel_tol * max(1.0, abs(float(best)))
    ok = finite & ((v >= best - tol) if maximise else (v <= best + tol))
    return np.flatnonzero(ok)


def pick_best(values: np.ndarray, rng: np.random.Generator, maximise: bool = True, rel_tol: float = 1e-9) -> int:
    """The best value's index; ties and near-ties (``best_indices``) are broken uniformly with ``rng``.

    The generator is drawn from only when there is more than one candidate, so decisions without ties
    consume no randomness (same seed, same decisions; no tie, the same as ``first_best``).
    """
    idx = best_indices(values, maximise, rel_tol)
    if idx.size == 1:
        return int(idx[0])
    return int(idx[int(rng.integers(idx.size))])


def _uniform_moves(belief: Belief, rng: np.random.Generator, n: int) -> np.ndarray:
    lo, hi = action_bounds(belief)
    return lo + (hi - lo) * rng.random((n, belief.space.dims))


class RandomPolicy:
    """Uniform random move (the training policy and the unplanned baseline)."""

    name = "random"

    def select(self, belief: Belief, rng: np.random.Generator) -> np.ndarray:
        return wrap_move(_uniform_moves(belief, rng, 1)[0])


class KernelQPolicy:
    """Eq. 22-23: maximise the kernel-weighted Q approximation over continuous moves."""

    name = "rl"

    def __init__(self, experience: ExperienceBase, kernel_width: float = 10.0, ekl: str = "fast",
                 bandwidth: float | None = None, az_step: float | None = None, el_step: float = 5.0,
                 n_mc: int = 64, floor_ratio: float = 1e-4, min_weight: float = 1e-12,
                 search_rounds: int = 3, search_candidates: int = 16, nm_maxfev: int = 40,
                 base_seed: int = 0, prior_weight: float = 0.0, refine: str = "auto",
                 subgrid_step: float = 0.1, grid_stride: int = 1, single_precision: bool = True) -> None:
        if experience.size == 0:
            raise ValueError("KernelQPolicy needs a non-empty experience base")
        if not (np.isfinite(kernel_width) and kernel_width > 0):
            raise ValueError(f"kernel_width (D of Eq. 31) must be > 0, got {kernel_width}")
        if ekl not in ("fast", "faithful"):
            raise ValueError(f"unknown EKL backend {ekl!r}; known: fast, faithful")
        self.experience = experience
        self.space: PoseSpace = experience.space
        self.kernel_width = float(kernel_width)
        self.ekl_name = ekl
        self.bandwidth = float(bandwidth) if bandwidth is not None else default_bandwidth(
            self.space, experience.n_particles, len(experience.class_names))
        if az_step is None:
            az_step = 1.0 if self.space.dims == 1 else 5.0
        self.min_weight = float(min_weight)
        if not (np.isfinite(prior_weight) and prior_weight >= 0):
            raise ValueError(f"prior_weight must be >= 0 (0: the paper's Eq. 22), got {prior_weight}")
        self.prior_weight = float(prior_weight)
        self.prior_q = float(np.min(experience.q))
        if refine not in REFINE_METHODS:
            raise ValueError(f"refine must be one of {REFINE_METHODS}, got {refine!r}")
        if refine == "auto":
            refine = "subgrid" if (ekl == "fast" and self.space.dims == 1) else "nelder-mead"
        if refine == "subgrid" and ekl != "fast":
            raise ValueError('refine="subgrid" needs ekl="fast" (the faithful backend refines with Nelder-Mead)')
        self.refine = refine
        if not (np.isfinite(subgrid_step) and subgrid_step > 0):
            raise ValueError(f"subgrid_step (degrees) must be > 0, got {subgrid_step}")
        self.subgrid_step = float(subgrid_step)
        self._grid1d: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        if int(grid_stride) < 1 or int(grid_stride) != grid_stride:
            raise ValueError(f"grid_stride must be an integer >= 1 (EKL grid cells per candidate move), got {grid_stride}")
        self.grid_stride = int(grid_stride)
        self.search_rounds = int(search_rounds)
        self.search_candidates = int(search_candidates)
        self.nm_maxfev = int(nm_maxfev)
        self.n_fallbacks = 0
        self._fallback = RandomPolicy()
        self._q = experience.q
        self._a = experience.actions
        self.backend: FastEKL | FaithfulEKL
        if ekl == "fast":
            self.backend = FastEKL(self.space, self.bandwidth, az_step=az_step, el_step=el_step,
                                   floor_ratio=floor_ratio, single_precision=single_precision)
            key: tuple = ("fast", self.bandwidth, az_step, el_step, floor_ratio, self.backend.single)
            backend = self.backend
            self._base: Any = experience.prepared(
                key, lambda e: backend.prepare_base(backend.prepare_many(e.beliefs())))
        else:
            self.backend = FaithfulEKL(self.space, self.bandwidth, n_mc=n_mc, floor_ratio=floor_ratio)
            key = ("faithful", self.bandwidth, n_mc, floor_ratio, base_seed)
            fb = self.backend

            def build(e: ExperienceBase) -> Any:
                rng = np.random.default_rng(base_seed)
                bel = e.beliefs()
                return fb.prepare_base([fb.prepare(b, rng) for b in bel], bel)

            self._base = experience.prepared(key, build)

    # ------------------------------------------------------------------------------ Q approximation

    def _log_kernel(self, dist: np.ndarray) -> np.ndarray:
        return -(dist / self.kernel_width) ** 2

    def _q_hat(self, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Eq. 22 for distances (C, N): Q-hat (C,) and the largest kernel weight (C,)."""
        lk = self._log_kernel(dist)
        top = lk.max(axis=-1, keepdims=True)
        if self.prior_weight > 0:
            w = np.exp(lk)
            q = ((w * self._q).sum(axis=-1) + self.prior_weight * self.prior_q) / (w.sum(axis=-1) + self.prior_weight)
            return q, np.exp(top[..., 0])
        w = np.exp(lk - top)
        q = (w * self._q).sum(axis=-1) / w.sum(axis=-1)
        return q, np.exp(top[..., 0])

    def q_hat(self, belief: Belief, actions: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """Q-hat(s, a) for candidate moves (C, D); the faithful backend draws its MC samples from ``rng``."""
        actions = np.asarray(actions, dtype=np.float64).reshape(-1, self.space.dims)
        dist = self._distances(self._prepare(belief, rng or np.random.default_rng(0)), actions)
        return self._q_hat(dist)[0]

    def _prepare(self, belief: Belief, rng: np.random.Generator) -> Any:
        belief.validate()
        if tuple(belief.class_names) != tuple(self.experience.class_names) or belief.space != self.space:
            raise ValueError(f"belief over classes {belief.class_names} in {belief.space} does not match the experience "
                             f"base ({self.experience.class_names} in {self.space}); use the scenario's own base")
        if self.ekl_name == "fast":
            assert isinstance(self.backend, FastEKL)
            return self.backend.profiles(self.backend.prepare(belief), self._base)
        assert isinstance(self.backend, FaithfulEKL)
        return self.backend.prepare(belief, rng)

    def _distances(self, prepared: Any, actions: np.ndarray, nearest: bool = False) -> np.ndarray:
        """d(theta(s, a_c), theta(s_k, a_k)) = d(s, theta(s_k, a_k - a_c)) for actions (C, D): (C, N)."""
        shifts = self._a[None, :, :] - actions[:, None, :]
        if self.ekl_name == "fast":
            assert isinstance(self.backend, FastEKL)
            return self.backend.interpolate(prepared, shifts, nearest=nearest)
        assert isinstance(self.backend, FaithfulEKL)
        return self.backend.shifted_distances(prepared, self._base, shifts)

    # ---------------------------------------------------------------------------------- selection

    def _grid_q_hat(self, profiles: np.ndarray, lo: np.ndarray,
                    hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Q-hat on the whole action grid of the fast backend: (candidates (J, D), Q-hat (J,), max weight (J,)).

        Moves on the grid shift every stored pair's profile by whole cells, so the look-up indices are
        separable. 1-D: exact linear interpolation (the fractional part of a_k is the same for every grid
        move); 2-D: the nearest grid shift (half a cell at most; the Nelder-Mead refinement interpolates).
        """
        assert isinstance(self.backend, FastEKL)
        g = self.backend.grid
        n = profiles.shape[0]
        ja = np.arange(g.n_az)
        az_moves = wrap_move(ja[:, None] * g.az_step)[:, 0]
        if self.space.dims == 1:
            keep, frac, idx = self._grid_index_1d()
            if profiles.dtype != keep.dtype:  # single precision: stay in float32 on the grid
                keep, frac = keep.astype(profiles.dtype), frac.astype(profiles.dtype)
            exact = keep * profiles + frac * np.roll(profiles, -1, axis=1)  # value at shift i + frac
            dist = np.take(exact.reshape(-1), idx)
            cand = az_moves[::self.grid_stride, None]
        else:
            u = np.mod(self._a[:, AZIMUTH] / g.az_step, g.n_az)
            ne, ne2 = g.n_el, 2 * g.n_el
            el_cells = np.arange(math.ceil(lo[1] / g.el_step - 1e-9), math.floor(hi[1] / g.el_step + 1e-9) + 1)
            if el_cells.size == 0:
                el_cells = np.array([0])
            iu = np.rint(u).astype(np.int64)
            iv = np.rint(self._a[:, ELEVATION] / g.el_step).astype(np.int64)
            idx_a = ((iu[None, :] - ja[:, None]) % g.n_az) * ne2 + (np.arange(n) * g.n_az * ne2)[None, :]
            idx_e = np.clip(iv[None, :] - el_cells[:, None], -ne, ne) % ne2
            dist = np.take(profiles.reshape(-1), (idx_a[:, None, :] + idx_e[None, :, :]).reshape(-1, n))
            aa, ee = np.meshgrid(az_moves, el_cells * g.el_step, indexing="ij")
            cand = np.column_stack([aa.ravel(), ee.ravel()])
        # w = exp(-(dist / D)^2), in place (dist is a fresh array)
        w = np.divide(dist, self.kernel_width, out=dist)
        np.square(w, out=w)
        np.negative(w, out=w)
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
        return cand, q, w.max(axis=1)

    def _grid_index_1d(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """1-D grid look-up, fixed per experience base: (1 - frac (N, 1), frac (N, 1), flat index (J, N))."""
        if self._grid1d is None:
            assert isinstance(self.backend, FastEKL)
            g = self.backend.grid
            n = self._a.shape[0]
            ja = np.arange(0, g.n_az, self.grid_stride)
            u = np.mod(self._a[:, AZIMUTH] / g.az_step, g.n_az)
            i0 = np.floor(u).astype(np.int64)
            frac = (u - i0)[:, None]
            idx = (i0[None, :] - ja[:, None]) % g.n_az + (np.arange(n) * g.n_az)[None, :]
            self._grid1d = (1.0 - frac, frac, idx)
        return self._grid1d

    def _refine_subgrid(self, prepared: Any, start: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                        scale: np.ndarray) -> tuple[np.ndarray, float]:
        """Q-hat at every point of a sub-grid of ``subgrid_step`` degrees within +-1 grid cell of ``start``
        (one vectorised evaluation); the best point (the centre first: it wins near-ties)."""
        axes = []
        for i in range(start.size):
            half = int(round(float(scale[i]) / self.subgrid_step))
            k = np.arange(-half, half + 1)
            off = np.concatenate([[0], k[k != 0]]) * self.subgrid_step
            axes.append(off)
        grids = np.meshgrid(*axes, indexing="ij")
        cands = start[None, :] + np.column_stack([gr.ravel() for gr in grids])
        inside = np.all((cands >= lo - 1e-12) & (cands <= hi + 1e-12), axis=1)
        cands = cands[inside]
        q = self._q_hat(self._distances(prepared, cands))[0]
        j = first_best(q)
        return cands[j].copy(), float(q[j])

    def _refine(self, prepared: Any, start: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                scale: np.ndarray) -> tuple[np.ndarray, float]:
        def objective(x: np.ndarray) -> float:
            return -float(self._q_hat(self._distances(prepared, x[None, :]))[0][0])

        simplex = [start]
        for i in range(start.size):
            v = start.copy()
            v[i] = np.clip(v[i] + scale[i], lo[i], hi[i]) if start[i] + scale[i] <= hi[i] else start[i] - scale[i]
            simplex.append(v)
        res = minimize(objective, start, method="Nelder-Mead", bounds=list(zip(lo, hi)),
                       options={"initial_simplex": np.array(simplex), "maxfev": self.nm_maxfev,
                                "xatol": 0.1, "fatol": 1e-7})
        return np.asarray(res.x, dtype=np.float64), -float(res.fun)

    def select(self, belief: Belief, rng: np.random.Generator) -> np.ndarray:
        lo, hi = action_bounds(belief)
        prepared = self._prepare(belief, rng)
        if self.ekl_name == "fast":
            assert isinstance(self.backend, FastEKL)
            cand, q, wmax = self._grid_q_hat(prepared, lo, hi)
            scale = self.backend.grid.steps * (self.grid_stride if self.space.dims == 1 else 1)
        else:
            cand, q, wmax = self._random_search(prepared, lo, hi, rng)
            scale = np.maximum((hi - lo) / 64.0, 0.5)
        if float(wmax.max()) < self.min_weight:
            self.n_fallbacks += 1
            log.info("kernel-Q policy: no stored state within reach (max kernel weight %.3g < %.3g); "
                     "falling back to a random move", float(wmax.max()), self.min_weight)
            return self._fallback.select(belief, rng)
        # ties: within 1e-9 of the best; the 1-D single-precision grid Q-hat (float32 sums over the stored
        # pairs) is good to a few 1e-7, so there ties are values within 1e-6 (2-D keeps 1e-9, its rule before)
        one_d_single = self.space.dims == 1 and q.dtype != np.float64
        best = pick_best(q, rng, rel_tol=1e-6 if one_d_single else 1e-9)
        refine = self._refine_subgrid if self.refine == "subgrid" else self._refine
        x, qx = refine(prepared, cand[best].copy(), lo, hi, scale)
        if qx < q[best]:
            x = cand[best]
        return wrap_move(x)

    def _random_search(self, prepared: Any, lo: np.ndarray, hi: np.ndarray,
                       rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Adaptive random search: uniform candidates, then Gaussian around the best, spread halving."""
        d = self.space.dims
        spread = (hi - lo) / 4.0
        all_c, all_q, all_w = [], [], []
        best = 0.5 * (lo + hi)
        for r in range(max(1, self.search_rounds)):
            if r == 0:
                c = lo + (hi - lo) * rng.random((self.search_candidates, d))
            else:
                c = best[None, :] + spread * rng.normal(size=(self.search_candidates, d))
                c[:, AZIMUTH] = wrap_move(c)[:, AZIMUTH]
                c = np.clip(c, lo, hi)
                spread = spread / 2.0
            q, w = self._q_hat(self._distances(prepared, c))
            all_c.append(c)
            all_q.append(q)
            all_w.append(w)
            cc, qq = np.concatenate(all_c), np.concatenate(all_q)
            best = cc[first_best(qq)]
        return np.concatenate(all_c), np.concatenate(all_q), np.concatenate(all_w)


class InformationGainPolicy:
    """One-step look-ahead: minimise the expected entropy of the next belief (classic baseline).

    For each candidate move, ``n_hypotheses`` (class, pose) hypotheses drawn from the current belief
    predict the next observation (``observation_model.expected_features`` at the moved pose); the
    posterior of a resampled support of ``n_support`` particles given that observation
    (``observation_model.log_likelihood``) gives an entropy; its mean over the hypotheses is the
    expected entropy. ``target="class"``: entropy of the class probabilities (Eq. 16); ``"belief"``:
    entropy of the particle weights. Ties and near-ties (within 1e-9) go to the first candidate.
    ``batched`` (default): the hypotheses of a candidate in one ``log_likelihood_many`` call when the
    observation model has it (the core likelihoods do), the same entropies to rounding (1e-9 tested);
    otherwise, or with ``batched=False``, one ``log_likelihood`` call per hypothesis.
    """

    name = "info_gain"

    def __init__(self, observation_model: Any, n_azimuth: int = 12, n_elevation: int = 3,
                 n_hypotheses: int = 16, n_support: int = 256, target: str = "class", batched: bool = True) -> None:
        if target not in ("class", "belief"):
            raise ValueError(f"target must be 'class' or 'belief', got {target!r}")
        for nm, v in (("n_azimuth", n_azimuth), ("n_elevation", n_elevation), ("n_hypotheses", n_hypotheses),
                      ("n_support", n_support)):
            if int(v) < 1:
                raise ValueError(f"{nm} must be >= 1, got {v}")
        self.model = observation_model
        self.n_azimuth = int(n_azimuth)
        self.n_elevation = int(n_elevation)
        self.n_hypotheses = int(n_hypotheses)
        self.n_support = int(n_support)
        self.target = target
        self.batched = bool(batched)

    def candidates(self, belief: Belief) -> np.ndarray:
        az = -180.0 + 360.0 * (np.arange(self.n_azimuth) + 1) / self.n_azimuth
        if belief.space.dims == 1:
            return az[:, None]
        lo, hi = action_bounds(belief)
        el = np.linspace(lo[1], hi[1], self.n_elevation) if self.n_elevation > 1 else np.array([0.0])
        aa, ee = np.meshgrid(az, el, indexing="ij")
        return np.column_stack([aa.ravel(), ee.ravel()])

    def expected_entropies(self, belief: Belief, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        belief.validate()
        space = belief.space
        w = belief.weights / belief.weights.sum()
        sup = rng.choice(belief.size, size=self.n_support, p=w)
        hyp = rng.choice(belief.size, size=self.n_hypotheses, p=w)
        cands = self.candidates(belief)
        if self.batched and hasattr(self.model, "log_likelihood_many"):
            return cands, self._expected_entropies_batched(belief, sup, hyp, cands)
        k = belief.n_classes
        out = np.empty(len(cands))
        for c, a in enumerate(cands):
            sup_poses = space.wrap(belief.poses[sup] + a)
            hyp_poses = space.wrap(belief.poses[hyp] + a)
            feats = np.asarray(self.model.expected_features(belief.classes[hyp], hyp_poses))
            ent = 0.0
            for h in range(self.n_hypotheses):
                ll = np.asarray(self.model.log_likelihood(feats[h], belief.classes[sup], sup_poses), dtype=np.float64)
                p = np.exp(ll - ll.max())
                p /= p.sum()
                if self.target == "class":
                    p = np.bincount(belief.classes[sup], weights=p, minlength=k)
                nz = p[p > 0]
                ent += float(-(nz * np.log(nz)).sum())
            out[c] = ent / self.n_hypotheses
        return cands, out

    def _expected_entropies_batched(self, belief: Belief, sup: np.ndarray, hyp: np.ndarray,
                                    cands: np.ndarray) -> np.ndarray:
        """The same expected entropies with the observations batched: the C x H predicted observations in
        one ``expected_features`` call, per candidate one ``log_likelihood_many`` call for its H observations
        at the moved support (the Gaussian evaluates Eq. 6 only at the model views the support needs), the
        entropies vectorised."""
        space = belief.space
        n_c, n_h = len(cands), self.n_hypotheses
        hyp_cls = belief.classes[hyp]
        sup_cls = belief.classes[sup]
        hyp_poses = space.wrap((belief.poses[hyp][None, :, :] + cands[:, None, :]).reshape(-1, space.dims))
        feats = np.asarray(self.model.expected_features(np.tile(hyp_cls, n_c), hyp_poses))
        ll = np.empty((n_c, n_h, sup.size))
        for c, a in enumerate(cands):
            ll[c] = self.model.log_likelihood_many(feats[c * n_h:(c + 1) * n_h], sup_cls,
                                                   space.wrap(belief.poses[sup] + a))
        with np.errstate(invalid="ignore"):
            p = np.exp(ll - ll.max(axis=-1, keepdims=True))
        p /= p.sum(axis=-1, keepdims=True)
        if self.target == "class":
            onehot = (sup_cls[:, None] == np.arange(belief.n_classes)[None, :]).astype(np.float64)
            p = p @ onehot  # (C, H, K)
        with np.errstate(divide="ignore", invalid="ignore"):
            terms = np.where(p > 0, p * np.log(np.where(p > 0, p, 1.0)), 0.0)
        return -terms.sum(axis=-1).mean(axis=-1)

    def select(self, belief: Belief, rng: np.random.Generator) -> np.ndarray:
        cands, ent = self.expected_entropies(belief, rng)
        return wrap_move(cands[first_best(ent, maximise=False)])


def make_policy(name: str, experience: ExperienceBase | None = None, observation_model: Any = None,
                **kwargs: Any) -> Policy:
    """A policy by name: ``rl`` (needs ``experience``), ``random``, ``info_gain`` (needs ``observation_model``)."""
    if name == "random":
        return RandomPolicy()
    if name == "rl":
        if experience is None:
            raise ValueError("policy 'rl' needs an experience base (train one first)")
        return KernelQPolicy(experience, **kwargs)
    if name == "info_gain":
        if observation_model is None:
            raise ValueError("policy 'info_gain' needs an observation model")
        return InformationGainPolicy(observation_model, **kwargs)
    raise ValueError(f"unknown policy {name!r}; known: {', '.join(POLICY_NAMES)}")
