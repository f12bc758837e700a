"""Condensation particle filter over (class, pose) (paper 4.1-4.2, Eq. 13-16).

One step for a new view taken after camera move ``a``:

1. ``predict(a)``: draw M particles from the current set in proportion to their weights
   (systematic or residual resampling) and propagate them with Eq. 15,
   ``pose += a + N(0, sigma_j)`` per axis; the class never changes. Azimuth is wrapped modulo 360,
   elevation reflected into its band (``PoseSpace.wrap``).
2. ``update(log_likelihood)``: weight every particle by the likelihood of the observed features,
   in log space with a log-sum-exp normalisation. A likelihood that is zero (-inf), NaN or
   otherwise useless for every particle keeps the prior weights and is reported as uninformative:
   the weights never become NaN.

The first view of an episode is fused with ``step(None, loglik_fn)`` (no move: weight the prior).
"""
from __future__ import annotations

import logging
from collections.abc import Callable, Sequence

import numpy as np

from .angles import AZIMUTH, ELEVATION, circular_mean
from .types import Belief, PoseSpace

__all__ = ["RESAMPLING_METHODS", "ParticleFilter", "residual_resample", "systematic_resample"]

log = logging.getLogger(__name__)

RESAMPLING_METHODS = ("systematic", "residual")
_GOLDEN = 0.5 * (np.sqrt(5.0) - 1.0)


def systematic_resample(weights: np.ndarray, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Indices of n draws by systematic resampling (one uniform offset, n evenly spaced pointers)."""
    w = np.asarray(weights, dtype=np.float64)
    n = w.size if n is None else int(n)
    cdf = np.cumsum(w)
    cdf /= cdf[-1]
    u = (rng.uniform() + np.arange(n)) / n
    return np.minimum(np.searchsorted(cdf, u, side="right"), w.size - 1)


def residual_resample(weights: np.ndarray, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Indices of n draws by residual resampling: floor(n w_i) copies of each particle, the rest
    drawn multinomially from the residual weights."""
    w = np.asarray(weights, dtype=np.float64)
    n = w.size if n is None else int(n)
    w = w / w.sum()
    counts = np.floor(n * w).astype(np.int64)
    idx = np.repeat(np.arange(w.size), counts)
    rest = n - int(counts.sum())
    if rest > 0:
        resid = n * w - counts
        cdf = np.cumsum(resid)
        cdf /= cdf[-1]
        extra = np.minimum(np.searchsorted(cdf, rng.uniform(size=rest), side="right"), w.size - 1)
        idx = np.concatenate([idx, extra])
    return idx


def _logsumexp(a: np.ndarray) -> float:
    """``scipy.special.logsumexp`` of a 1-D float64 array with a finite maximum, the same operations in the
    same order (the maximal terms are taken out of the sum: ``log1p(sum exp(a - max) / m) + log(m) + max``
    with m the number of maximal terms), without its array-API dispatch; bit-identical (tested)."""
    a_max = a.max()
    mask = a == a_max
    m = float(np.count_nonzero(mask))
    with np.errstate(under="ignore"):
        s = np.exp(np.where(mask, -np.inf, a) - a_max).sum()
    if s != 0:
        s = s / m
    return float(np.log1p(s) + np.log(m) + a_max)


class ParticleFilter:
    """Condensation over samples (class, pose) with weights summing to 1.

    ``motion_sigma``: Eq. 15's sigma_j in degrees, a scalar (every axis) or one per axis.
    ``rng``: a ``numpy.random.Generator`` or a seed. ``resampling``: "systematic" or "residual".
    """

    def __init__(self, class_names: Sequence[str], space: PoseSpace, n_particles: int,
                 motion_sigma: float | Sequence[float] | np.ndarray = 1.0,
                 rng: np.random.Generator | int | None = None, resampling: str = "systematic") -> None:
        self.class_names = tuple(class_names)
        if not self.class_names:
            raise ValueError("class_names must name at least one class")
        self.space = space
        k = len(self.class_names)
        if int(n_particles) < k:
            raise ValueError(f"n_particles must be >= the number of classes ({k}), got {n_particles}")
        self.n_particles = int(n_particles)
        self.motion_sigma = space.per_axis(motion_sigma, "motion_sigma")
        if resampling not in RESAMPLING_METHODS:
            raise ValueError(f"resampling must be one of {RESAMPLING_METHODS}, got {resampling!r}")
        self.resampling = resampling
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.last_update_informative = True
        self.n_uninformative_updates = 0
        self.reset()

    # -- state -------------------------------------------------------------------------------
    def reset(self) -> Belief:
        """Uniform prior: an equal (deterministic) share of particles per class, poses spread evenly.

        1-D: class k gets n_k particles at azimuths ``i * 360 / n_k`` (1440 = 4 x 360 gives 1-degree
        steps). 2-D: a rank-1 (golden-ratio) lattice over the azimuth x elevation band.
        """
        k = len(self.class_names)
        base, extra = divmod(self.n_particles, k)
        classes, poses = [], []
        for c in range(k):
            n = base + (1 if c < extra else 0)
            i = np.arange(n, dtype=np.float64)
            az = i * 360.0 / n
            if self.space.dims == 1:
                p = az[:, None]
            else:
                lo, hi = self.space.elevation_range
                el = lo + (hi - lo) * np.mod(i * _GOLDEN + 0.5 / n, 1.0)
                p = np.column_stack([az, el])
            classes.append(np.full(n, c, dtype=np.int64))
            poses.append(p)
        self.classes = np.concatenate(classes)
        self.poses = np.concatenate(poses)
        self.weights = np.full(self.n_particles, 1.0 / self.n_particles)
        self.last_update_informative = True
        self.n_uninformative_updates = 0
        return self.belief

    @property
    def belief(self) -> Belief:
        """A copy of the particle set as a ``Belief``."""
        return Belief(self.class_names, self.classes.copy(), self.poses.copy(), self.weights.copy(), self.space)

    def set_belief(self, belief: Belief) -> None:
        """Replace the particle set (e.g. to look ahead from a stored state); the particle count follows it."""
        belief.validate()
        if tuple(belief.class_names) != self.class_names:
            raise ValueError(f"belief classes {belief.class_names} differ from the filter's {self.class_names}")
        if belief.space != self.space:
            raise ValueError(f"belief space {belief.space} differs from the filter's {self.space}")
        self.classes = belief.classes.copy()
        self.poses = self.space.wrap(belief.poses)
        self.weights = belief.weights / belief.weights.sum()
        self.n_particles = belief.size

    # -- Condensation ------------------------------------------------------------------------
    def resample(self) -> None:
        """Draw the particles anew in proportion to their weights; the weights become equal."""
        fn = systematic_resample if self.resampling == "systematic" else residual_resample
        idx = fn(self.weights, self.rng, self.n_particles)
        self.classes = self.classes[idx]
        self.poses = self.poses[idx]
        self.weights = np.full(self.n_particles, 1.0 / self.n_particles)

    def predict(self, action: np.ndarray | Sequence[float]) -> None:
        """Resample by weight and propagate by Eq. 15 for the commanded move ``action`` (degrees)."""
        a = self.space.check_action(np.asarray(action, dtype=np.float64))
        self.resample()
        noise = self.rng.standard_normal(self.poses.shape) * self.motion_sigma[None, :]
        self.poses = self.space.wrap(self.poses + a[None, :] + noise)

    def update(self, log_likelihood: np.ndarray) -> bool:
        """Weight the particles by ``exp(log_likelihood)`` (shape (M,)); return whether it was informative.

        NaN entries count as zero likelihood; +inf entries share all the weight. If no particle has
        a finite positive posterior weight, the prior weights are kept and False is returned (also
        stored in ``last_update_informative``; ``n_uninformative_updates`` counts them).
        """
        ll = np.asarray(log_likelihood, dtype=np.float64).reshape(-1)
        if ll.shape != (self.n_particles,):
            raise ValueError(f"log_likelihood must have shape ({self.n_particles},), got {np.shape(log_likelihood)}")
        if np.isnan(ll).any():
            ll = np.where(np.isnan(ll), -np.inf, ll)
        if (ll == np.inf).any():
            ll = np.where(ll == np.inf, 0.0, -np.inf)
        with np.errstate(divide="ignore"):
            lw = np.log(self.weights) + ll
        total = _logsumexp(lw) if np.any(np.isfinite(lw)) else -np.inf
        if not np.isfinite(total):
            self.last_update_informative = False
            self.n_uninformative_updates += 1
            log.warning("likelihood is zero or invalid for every particle: kept the prior weights")
            return False
        w = np.exp(lw - total)
        self.weights = w / w.sum()
        self.last_update_informative = True
        return True

    def step(self, action: np.ndarray | Sequence[float] | None,
             loglik_fn: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> bool:
        """One fusion step: ``predict(action)`` unless action is None, then weight by
        ``loglik_fn(classes (M,), poses (M, D)) -> (M,)``. Returns ``update``'s flag."""
        if action is not None:
            self.predict(action)
        return self.update(loglik_fn(self.classes, self.poses))

    # -- estimates ---------------------------------------------------------------------------
    def class_probabilities(self) -> np.ndarray:
        """Eq. 16: the summed weight per class, shape (K,)."""
        return np.bincount(self.classes, weights=self.weights, minlength=len(self.class_names))

    def effective_sample_size(self) -> float:
        return float(1.0 / np.sum(self.weights ** 2))

    def pose_estimates(self) -> np.ndarray:
        """Per-class pose estimate, shape (K, D): weighted circular mean of azimuth (degrees in
        [0, 360)), weighted mean of elevation. A class whose particles all have weight 0 uses equal
        weights; a class without particles gives NaN (``pose_estimates``)."""
        return pose_estimates(self.belief)


def pose_estimates(belief: Belief, of_class: int | None = None) -> np.ndarray:
    """Pose estimates of a belief: the weighted circular mean of the azimuth (degrees in [0, 360)) and the
    weighted mean of the elevation of a class's particles.

    ``of_class=None``: every class, shape (K, D); a class whose particles all have weight 0 uses equal
    weights, a class without particles gives NaN. ``of_class=c``: class c's estimate, shape (D,), from its
    normalised weights -- the pose the system reports for the most probable class (``episode.StepRecord``,
    the termination node); NaN when its particles have no weight.
    """
    if of_class is not None:
        sel = belief.classes == of_class
        w = belief.weights[sel]
        p = belief.poses[sel]
        if w.sum() <= 0:
            return np.full(belief.space.dims, np.nan)
        w = w / w.sum()
        rad = np.deg2rad(p[:, AZIMUTH])
        az = circular_mean(np.dot(w, np.sin(rad)), np.dot(w, np.cos(rad)))
        if belief.space.dims == 1:
            return np.array([az])
        return np.array([az, float(np.dot(w, p[:, ELEVATION]))])
    k, d = belief.n_classes, belief.space.dims
    w = np.asarray(belief.weights, dtype=np.float64)
    cls = belief.classes
    wsum = np.bincount(cls, weights=w, minlength=k)
    count = np.bincount(cls, minlength=k)
    w_eff = np.where(wsum[cls] > 0, w, 1.0)  # classes with zero mass: equal weights
    rad = np.deg2rad(belief.poses[:, AZIMUTH])
    s = np.bincount(cls, weights=w_eff * np.sin(rad), minlength=k)
    c = np.bincount(cls, weights=w_eff * np.cos(rad), minlength=k)
    out = np.full((k, d), np.nan)
    has = count > 0
    out[has, AZIMUTH] = circular_mean(s[has], c[has])
    if d == 2:
        tot = np.bincount(cls, weights=w_eff, minlength=k)
        e = np.bincount(cls, weights=w_eff * belief.poses[:, ELEVATION], minlength=k)
        out[has, ELEVATION] = e[has] / tot[has]
    return out
