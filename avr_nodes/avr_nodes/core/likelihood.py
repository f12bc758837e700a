"""Likelihoods p(features | class, pose) (paper 3.3), in log space and continuous in pose (Eq. 7).

- ``GibbsLikelihood(model, mu)``, Eq. 5: ``p = exp(-d / mu) / mu`` on the feature distance d
  (Euclidean for PCA, Eq. 2; geometric mean of block distances with the shift search for wavelets,
  Eq. 4): an exponential density over d >= 0.
- ``GaussianLikelihood(model)``, Eq. 6: ``N(c | mu_view, Sigma_view)`` with the statistics of the
  model's noisy copies (full or diagonal covariance). With a shift search, the best shift counts.

Both evaluate the observed features once at every model view (``log_likelihood_at_views``,
shape (K, *view_shape)) and then interpolate per particle between the neighbouring model views:
linear in azimuth (circular), bilinear in azimuth x elevation. The interpolation is of the log
likelihood (a geometric interpolation of the densities), so nothing underflows; it passes through
the model views exactly. Poses beyond the outermost model elevations use the nearest row.
``expected_features(classes, poses)`` interpolates the model features in the same way (look-ahead).

Calibration (measured on the simulator's cups renders with ``tools/quality/cups_quality.py``): the
Gaussian's statistics must cover what a real observation differs by from its model view -- the pose
off the grid, pixel shifts, noise -- and must not differ between classes where the classes look the
same. ``core.model.build_model`` estimates them that way by default (common perturbations for every
class, pose-jittered and shifted copies, optional pooling); see its docstring. For Eq. 5, the
mu sets how sharp the likelihood is; ``estimate_gibbs_mu`` calibrates it on labelled off-grid views
(the mu that maximises the true classes' mean one-view log posterior).
"""
from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import logsumexp

from .angles import AZIMUTH, ELEVATION, wrap_azimuth
from .model import ObjectModel

__all__ = ["GaussianLikelihood", "GibbsLikelihood", "ViewInterpolator", "estimate_gibbs_mu"]

_LOG_2PI = np.log(2.0 * np.pi)


@functools.lru_cache(maxsize=1)
def numpy_blas_single_threaded() -> bool:
    """Whether numpy's OpenBLAS runs one thread (the experiment workers set that). With more threads a
    matrix product of a few rows by a few hundred columns can take milliseconds instead of microseconds on a
    busy machine (thread wake-ups; measured 5-12 ms for 16 x 100 by 100 x 512 with 2 threads under load), so
    the batched likelihood then uses one matrix-vector product per observation instead. Unknown: False."""
    try:
        import ctypes

        with open("/proc/self/maps") as maps:
            paths = sorted({line.split()[-1] for line in maps if "openblas" in line.lower() and "numpy" in line})
        for path in paths:
            lib = ctypes.CDLL(path)
            for name in ("scipy_openblas_get_num_threads64_", "openblas_get_num_threads64_",
                         "scipy_openblas_get_num_threads", "openblas_get_num_threads"):
                fn = getattr(lib, name, None)
                if fn is not None:
                    fn.restype = ctypes.c_int
                    return int(fn()) == 1
    except (OSError, ValueError, AttributeError):
        pass
    return False


def _rows_times(x: np.ndarray, a: np.ndarray) -> np.ndarray:
    """``x @ a.T`` for x (S, P), a (V, P): one product when BLAS is single-threaded, else per row."""
    if numpy_blas_single_threaded() or x.shape[0] == 1:
        return x @ a.T
    return np.stack([a @ row for row in x])


class ViewInterpolator:
    """Interpolation weights from the model's view grid to arbitrary poses.

    ``weights(poses)`` gives, per pose, the flat indices of its 2 (1-D) or 4 (2-D) neighbouring views
    and their weights (summing to 1).
    """

    def __init__(self, model: ObjectModel) -> None:
        self.dims = model.space.dims
        self.az = model.azimuths
        self.el = model.elevations
        self.view_shape = model.view_shape
        self._az_next = np.roll(self.az, -1)
        gap = wrap_azimuth(self._az_next - self.az)
        self._az_gap = np.where(gap > 0, gap, 360.0)  # a single view: no interpolation partner

    def _axis_az(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        a = wrap_azimuth(a)
        i0 = np.searchsorted(self.az, a, side="right") - 1
        i0 = np.where(i0 < 0, self.az.size - 1, i0)
        t = wrap_azimuth(a - self.az[i0]) / self._az_gap[i0]
        i1 = (i0 + 1) % self.az.size
        return i0, i1, np.clip(t, 0.0, 1.0)

    def _axis_el(self, e: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        assert self.el is not None
        el = self.el
        if el.size == 1:
            z = np.zeros(e.shape, dtype=np.int64)
            return z, z, np.zeros(e.shape)
        ec = np.clip(e, el[0], el[-1])
        j0 = np.clip(np.searchsorted(el, ec, side="right") - 1, 0, el.size - 2)
        t = (ec - el[j0]) / (el[j0 + 1] - el[j0])
        return j0, j0 + 1, np.clip(t, 0.0, 1.0)

    def weights(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(index (M, n), weight (M, n)) with n = 2 (1-D) or 4 (2-D), flat view indices."""
        p = np.asarray(poses, dtype=np.float64).reshape(-1, self.dims)
        i0, i1, ta = self._axis_az(p[:, AZIMUTH])
        if self.dims == 1:
            return np.stack([i0, i1], axis=1), np.stack([1.0 - ta, ta], axis=1)
        j0, j1, te = self._axis_el(p[:, ELEVATION])
        n_el = self.view_shape[1]
        idx = np.stack([i0 * n_el + j0, i1 * n_el + j0, i0 * n_el + j1, i1 * n_el + j1], axis=1)
        w = np.stack([(1 - ta) * (1 - te), ta * (1 - te), (1 - ta) * te, ta * te], axis=1)
        return idx, w


class _ViewLikelihood:
    def __init__(self, model: ObjectModel) -> None:
        self.model = model
        self.extractor = model.extractor
        self.interpolator = ViewInterpolator(model)
        self.n_classes = model.n_classes

    def log_likelihood_at_views(self, features: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def observe(self, image: np.ndarray) -> np.ndarray:
        """The observed features of an image, as ``log_likelihood`` takes them."""
        return self.extractor.observe(image)

    def _neighbours(self, classes: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per particle: its class (M,), the flat indices of its neighbouring model views and their weights
        (M, n) (Eq. 7)."""
        cls = np.asarray(classes, dtype=np.int64).reshape(-1)
        idx, w = self.interpolator.weights(poses)
        if idx.shape[0] != cls.shape[0]:
            raise ValueError(f"classes ({cls.shape[0]},) and poses ({idx.shape[0]}, D) must have the same length")
        return cls, idx, w

    @staticmethod
    def _blend(vals: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The weighted sum over the last axis; weights of exactly 0 must not turn a -inf neighbour into NaN."""
        return np.sum(w * np.where(w > 0, vals, 0.0), axis=-1)

    def interpolate(self, at_views: np.ndarray, classes: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """Interpolate per-view values (K, *view_shape) to particles: (M,)."""
        cls, idx, w = self._neighbours(classes, poses)
        return self._blend(np.asarray(at_views).reshape(self.n_classes, -1)[cls[:, None], idx], w)

    def log_likelihood(self, features: np.ndarray, classes: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """log p(features | class, pose) for M particles (classes (M,), poses (M, D)): (M,).

        ``features``: one observation, the model's feature shape (or, for an extractor with a shift search, one
        per shift); any other shape is a ValueError naming both lengths."""
        self.check_observation(features)
        return self.interpolate(self.log_likelihood_at_views(features), classes, poses)

    def check_observation(self, features: np.ndarray) -> None:
        """ValueError unless ``features`` has the model's feature shape (or ``(n_shifts, *shape)`` with shifts)."""
        obs, shape = np.shape(features), tuple(self.model.feature_shape)
        with_shifts = hasattr(self.extractor, "shifts") and len(obs) == len(shape) + 1 and obs[1:] == shape
        if obs != shape and not with_shifts:
            raise ValueError(f"features: {int(np.prod(obs))} values of shape {obs}, the model has "
                             f"{int(np.prod(shape))} per view (shape {shape}): is the extractor the model's?")

    def log_likelihood_at_views_many(self, features: np.ndarray) -> np.ndarray:
        """``log_likelihood_at_views`` for S observations at once: features (S, *one observation's shape)
        -> (S, K, *view_shape). Here one observation after the other (exactly the single results); the
        Gaussian overrides it with one matrix product for all of them."""
        feats = np.asarray(features)
        return np.stack([self.log_likelihood_at_views(f) for f in feats])

    def log_likelihood_many(self, features: np.ndarray, classes: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """``log_likelihood`` for S observations at the same M particles: (S, M)."""
        return self.interpolate_many(self.log_likelihood_at_views_many(features), classes, poses)

    def interpolate_many(self, at_views: np.ndarray, classes: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """``interpolate`` for S sets of per-view values at once: (S, K, *view_shape) -> (S, M), each row
        exactly what ``interpolate`` gives for that set."""
        cls, idx, w = self._neighbours(classes, poses)
        flat = np.asarray(at_views)
        return self._blend(flat.reshape(flat.shape[0], self.n_classes, -1)[:, cls[:, None], idx], w)  # (S, M)

    def _expected_table(self) -> tuple[np.ndarray, tuple[int, ...]]:
        """What ``expected_features`` interpolates, (K, V, F'), and one result's shape: the model features."""
        return self.model.features.reshape(self.n_classes, self.model.n_views, -1), tuple(self.model.feature_shape)

    def expected_features(self, classes: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """The model features interpolated to (class, pose) (Eq. 7): (M, *feature_shape); the Gaussian gives
        its Eq. 6 means, (M, F)."""
        cls, idx, w = self._neighbours(classes, poses)
        table, shape = self._expected_table()
        return np.einsum("mn,mnf->mf", w, table[cls[:, None], idx]).reshape(cls.shape[0], *shape)


class GibbsLikelihood(_ViewLikelihood):
    """Eq. 5: ``log p = -log(mu) - d / mu`` with d the extractor's feature distance (mu > 0)."""

    def __init__(self, model: ObjectModel, mu: float) -> None:
        if not (np.isfinite(mu) and mu > 0):
            raise ValueError(f"Gibbs parameter mu must be > 0 (a feature distance scale), got {mu}")
        super().__init__(model)
        self.mu = float(mu)

    def log_density_of_distance(self, d: np.ndarray) -> np.ndarray:
        """Eq. 5 as a function of the distance; integrates to 1 over d in [0, inf)."""
        return -np.log(self.mu) - np.asarray(d, dtype=np.float64) / self.mu

    def distances_at_views(self, features: np.ndarray) -> np.ndarray:
        return self.extractor.distance(features, self.model.features)

    def log_likelihood_at_views(self, features: np.ndarray) -> np.ndarray:
        return self.log_density_of_distance(self.distances_at_views(features))


class GaussianLikelihood(_ViewLikelihood):
    """Eq. 6: a normal density per model view from the model's noisy-copy statistics.

    Two optional guards against over-confidence (both off by default, which is Eq. 6 as it stands):
    ``variance_floor`` adds ``variance_floor x`` (the mean variance of the model features across all
    views) to every covariance diagonal, so pose/appearance differences the noisy copies did not cover
    are not scored as impossibly unlikely; ``temperature`` T > 0 divides the log likelihood
    (a tempered likelihood, p^(1/T)).
    """

    def __init__(self, model: ObjectModel, variance_floor: float = 0.0, temperature: float = 1.0) -> None:
        if not model.has_statistics:
            raise ValueError("GaussianLikelihood needs a model with view statistics: build it with n_noisy >= 2")
        if not (np.isfinite(variance_floor) and variance_floor >= 0):
            raise ValueError(f"variance_floor must be >= 0 (a fraction of the feature variance), got {variance_floor}")
        if not (np.isfinite(temperature) and temperature > 0):
            raise ValueError(f"temperature must be > 0, got {temperature}")
        super().__init__(model)
        assert model.stat_mean is not None and model.stat_cov is not None
        self.variance_floor = float(variance_floor)
        self.temperature = float(temperature)
        self.mean = model.stat_mean.reshape(self.n_classes * model.n_views, -1)  # (V, F)
        f = self.mean.shape[1]
        floor = self.variance_floor * float(self.mean.var(axis=0).mean()) if self.variance_floor else 0.0
        self._whiten: np.ndarray | None
        self._inv_std: np.ndarray | None
        if model.covariance == "full":
            cov = model.stat_cov.reshape(-1, f, f) + floor * np.eye(f)
            chol = np.linalg.cholesky(cov)
            eye = np.broadcast_to(np.eye(f), cov.shape)
            self._whiten = np.linalg.solve(chol, eye)  # L^-1, (V, F, F)
            logdet = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
            self._inv_std = None
        else:
            var = model.stat_cov.reshape(-1, f) + floor
            self._whiten = None
            self._inv_std = 1.0 / np.sqrt(var)
            logdet = np.log(var).sum(axis=1)
        self._log_norm = -0.5 * (f * _LOG_2PI + logdet)  # (V,)
        self.feature_dim = f
        self._quad: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    def _quadratic_form(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Eq. 6's Mahalanobis term as a quadratic polynomial of the observation o (features centred at
        ``c``, the mean of all model means, so the terms stay small): for view v,
        ``|W_v (o - m_v)|^2 = o' A_v o' - 2 o' b_v + e_v`` with ``A_v = W_v^T W_v``, ``b_v = A_v m'_v``,
        ``e_v = m'_v A_v m'_v`` (o' = o - c, m' = m - c). Returns (c (F,), A (V, F*F) or the inverse
        variances (V, F) for a diagonal covariance, b (V, F), e (V,))."""
        if self._quad is None:
            c = self.mean.mean(axis=0)
            mc = self.mean - c
            if self._whiten is not None:
                a = np.einsum("vki,vkj->vij", self._whiten, self._whiten)  # (V, F, F)
                b = np.einsum("vij,vj->vi", a, mc)
                e = np.einsum("vi,vi->v", mc, b)
                self._quad = (c, a.reshape(a.shape[0], -1), b, e)
            else:
                assert self._inv_std is not None
                iv = self._inv_std ** 2
                b = iv * mc
                self._quad = (c, iv, b, np.einsum("vi,vi->v", mc, b))
        return self._quad

    def _many_at(self, features: np.ndarray, views: np.ndarray | None) -> np.ndarray:
        """Eq. 6 for S observations at the flat views ``views`` (all when None): (S, V')."""
        obs = np.asarray(features, dtype=np.float64)
        if obs.ndim == 0 or obs[0].size % self.feature_dim:
            raise ValueError(f"features must be (S, F) or (S, n_shifts, F) with F = {self.feature_dim}, got {obs.shape}")
        s = obs.shape[0]
        o = obs.reshape(s, -1, self.feature_dim)  # (S, n_shifts, F)
        n_sh = o.shape[1]
        c, a, b, e = self._quadratic_form()
        log_norm = self._log_norm
        if views is not None:
            a, b, e, log_norm = a[views], b[views], e[views], log_norm[views]
        oc = o.reshape(-1, self.feature_dim) - c  # (S * n_shifts, F)
        if self._whiten is not None:
            outer = (oc[:, :, None] * oc[:, None, :]).reshape(oc.shape[0], -1)
            quad = _rows_times(outer, a)  # (S * n_shifts, V')
        else:
            quad = _rows_times(oc * oc, a)
        maha = quad - 2.0 * _rows_times(oc, b) + e[None, :]
        ll = log_norm[None, :] - 0.5 * np.maximum(maha, 0.0)
        best = ll.reshape(s, n_sh, -1).max(axis=1)
        if self.temperature != 1.0:
            best = best / self.temperature
        return best

    def log_likelihood_many(self, features: np.ndarray, classes: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """``log_likelihood`` for S observations at the same M particles, (S, M): Eq. 6 only at the model
        views the particles interpolate between (their union), then Eq. 7 as ``interpolate``."""
        cls, idx, w = self._neighbours(classes, poses)
        flat = cls[:, None] * self.model.n_views + idx  # (M, n) flat view indices
        views, inverse = np.unique(flat, return_inverse=True)
        return self._blend(self._many_at(features, views)[:, inverse.reshape(flat.shape)], w)  # (S, M)

    def log_likelihood_at_views_many(self, features: np.ndarray) -> np.ndarray:
        """``log_likelihood_at_views`` for S observations, (S, F) or (S, n_shifts, F) -> (S, K, *view_shape),
        with one matrix product for all of them (the quadratic form of ``_quadratic_form``; equal to the
        one-observation path to rounding, about 1e-12 relative)."""
        obs = np.asarray(features)
        return self._many_at(obs, None).reshape(obs.shape[0], self.n_classes, *self.model.view_shape)

    def log_likelihood_at_views(self, features: np.ndarray) -> np.ndarray:
        obs = np.asarray(features, dtype=np.float64)
        if obs.size % self.feature_dim:
            raise ValueError(f"features have {obs.size} values, the model has {self.feature_dim} per view")
        obs = obs.reshape(-1, self.feature_dim)  # (S, F): several shifts -> best fit
        best = None
        for o in obs:
            diff = o[None, :] - self.mean  # (V, F)
            if self._whiten is not None:
                z = np.einsum("vij,vj->vi", self._whiten, diff)
            else:
                z = diff * self._inv_std
            ll = self._log_norm - 0.5 * np.einsum("vi,vi->v", z, z)
            best = ll if best is None else np.maximum(best, ll)
        assert best is not None
        if self.temperature != 1.0:
            best = best / self.temperature
        return best.reshape(self.n_classes, *self.model.view_shape)

    def _expected_table(self) -> tuple[np.ndarray, tuple[int, ...]]:
        """The Eq. 6 means (K, V, F): ``expected_features`` gives the mean feature at (class, pose), (M, F)."""
        return self.mean.reshape(self.n_classes, self.model.n_views, -1), (self.feature_dim,)


def estimate_gibbs_mu(model: ObjectModel, images: Sequence[np.ndarray] | np.ndarray, classes: Sequence[int] | np.ndarray,
                      poses: np.ndarray | None = None, method: str = "calibrated",
                      bounds: tuple[float, float] = (1e-4, 1e4)) -> float:
    """mu of Eq. 5 from observations of known class (and, for ``method="ml"``, pose).

    - ``"calibrated"`` (default): the mu whose one-view class posterior (uniform prior over the
      classes and the model's view grid, the pose marginalised) gives the observations' true classes the
      highest mean log probability -- the proper-scoring-rule (cross-entropy) calibration of the
      likelihood's sharpness. A too small mu is certain of wrong classes on ambiguous views, a too large
      one never becomes certain; this picks the balance the data show. ``poses`` are not needed.
    - ``"ml"``: Eq. 5 read as the exponential density of the distance, whose maximum-likelihood scale
      is the mean distance of each observation to the model at its true class and pose (interpolated,
      Eq. 7). On the figures set this is far too flat to recognise anything (the class differences are
      small against the noise distance): use it only as a reference.

    Use views that are NOT model views (off-grid poses, with the scenario's image noise and shifts):
    those are what the filter meets. ``bounds``: the search interval of mu.
    """
    cls = np.asarray(classes, dtype=np.int64).reshape(-1)
    if cls.size == 0 or len(images) != cls.size:
        raise ValueError(f"estimate_gibbs_mu needs one image per class label; got {len(images)} images, "
                         f"{cls.size} classes")
    if np.any((cls < 0) | (cls >= model.n_classes)):
        raise ValueError(f"classes must be in [0, {model.n_classes}), got {np.unique(cls).tolist()}")
    lik = GibbsLikelihood(model, mu=1.0)
    if method == "ml":
        if poses is None:
            raise ValueError('estimate_gibbs_mu(method="ml") needs the true poses of the observations')
        ps = np.asarray(poses, dtype=np.float64).reshape(cls.size, -1)
        # log p = -d at mu = 1: the interpolated distance
        d = np.array([-lik.log_likelihood(lik.observe(img), cls[i:i + 1], ps[i:i + 1])[0]
                      for i, img in enumerate(images)])
        mu = float(np.mean(d))
    elif method == "calibrated":
        lo, hi = (float(b) for b in bounds)
        if not (0 < lo < hi and np.isfinite(hi)):
            raise ValueError(f"bounds must satisfy 0 < lo < hi < inf, got {bounds}")
        dist = np.stack([lik.distances_at_views(lik.observe(img)).reshape(model.n_classes, -1) for img in images])
        rows = np.arange(cls.size)

        def loss(log_mu: float) -> float:
            z = -dist / np.exp(log_mu)  # (N, K, V); -log(mu) cancels in the posterior
            per_class = logsumexp(z, axis=2)  # the pose marginalised over the view grid
            return float(-np.mean(per_class[rows, cls] - logsumexp(per_class, axis=1)))

        res = minimize_scalar(loss, bounds=(np.log(lo), np.log(hi)), method="bounded", options={"xatol": 1e-3})
        mu = float(np.exp(res.x))
    else:
        raise ValueError(f'method must be "calibrated" or "ml", got {method!r}')
    if not (np.isfinite(mu) and mu > 0):
        raise ValueError(f"the observations match the model exactly (mu estimate {mu}); mu cannot be estimated "
                         "from them: use views off the model grid, with noise")
    return mu
