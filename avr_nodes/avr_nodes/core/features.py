"""Feature extraction (paper 3.1, 3.2): PCA eigenspace (Eq. 1-2) and local wavelet features (Eq. 3-4).

Both extractors share one interface, used by the object model and the likelihoods:

- ``extract(image)``: the feature of one image (PCA: (N_c,); wavelet: (n_blocks, 2)), the form stored
  in the model for every view; ``extract_many(images)`` stacks them.
- ``observe(image)``: what is compared against the model for an observed image (PCA: the same
  vector; wavelet: the features of every shifted copy of the image, (n_shifts, n_blocks, 2)).
- ``distance(observed, model_features (L, ...)) -> (L,)``: Eq. 2 (Euclidean) or Eq. 4 (geometric
  mean of per-block Euclidean distances clipped to [floor, cap], best fit over the shifts; see WaveletFeatures).
- ``config()`` (JSON-able, for checksums), ``to_arrays()`` / ``from_arrays()`` for saving.

Images are uint8 ``(H, W)`` or ``(H, W, 3)``; ``to_grey`` turns them into float64 intensities in [0, 1].
"""
from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np
import pywt

__all__ = ["DEFAULT_DISTANCE_CAP", "DEFAULT_DISTANCE_FLOOR", "JOHNSTON_8TAP", "LEGACY_DISTANCE_FLOOR", "FeatureExtractor", "PCAFeatures", "WaveletFeatures", "extractor_from_config",
           "johnston_wavelet", "shift_image", "to_grey"]

#: Johnston 8-tap QMF low-pass filter (paper Ref. 32).
JOHNSTON_8TAP = np.array([0.00938715, -0.07065183, 0.06942827, 0.48998080,
                          0.48998080, 0.06942827, -0.07065183, 0.00938715])
#: The 25 shifts of the paper's section 6.3: {-16, -8, 0, 8, 16}^2 pixels (dy, dx).
PAPER_SHIFTS = tuple((dy, dx) for dy in (-16, -8, 0, 8, 16) for dx in (-16, -8, 0, 8, 16))
_LUMA = np.array([0.299, 0.587, 0.114])
#: Eq. 4's per-block distance floor as the paper (and this code before) had it: exactly matching blocks
#: then dominate the geometric mean (tools/quality/README.md).
LEGACY_DISTANCE_FLOOR = 1e-12
#: Default per-block distance floor and cap of Eq. 4 (a departure from the paper, measured on objects10
#: in tools/quality/README.md): blocks are clipped to [0.05, 0.5] before the geometric mean.
DEFAULT_DISTANCE_FLOOR = 0.05
DEFAULT_DISTANCE_CAP = 0.5


def to_grey(image: np.ndarray) -> np.ndarray:
    """float64 (H, W) intensities: uint8 scaled to [0, 1]; RGB by ITU-R 601 luma; floats kept as they are."""
    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] in (3, 4):
        return _intensities(a, colour=True)
    if a.ndim == 2:
        return _intensities(a, colour=False)
    raise ValueError(f"image must have shape (H, W) or (H, W, 3), got {a.shape}")


def _intensities(a: np.ndarray, colour: bool) -> np.ndarray:
    """float64 intensities of image(s) ``a``: the luma of the first three channels (``colour``) or the values,
    uint8 scaled to [0, 1]."""
    g = a[..., :3].astype(np.float64) @ _LUMA if colour else a.astype(np.float64)
    if a.dtype == np.uint8:
        g /= 255.0
    return g


def _grey_batch(images: np.ndarray | Sequence[np.ndarray]) -> np.ndarray:
    arr = np.asarray(images)
    if arr.ndim not in (3, 4):
        raise ValueError(f"images must have shape (N, H, W) or (N, H, W, 3), got {arr.shape}")
    return _intensities(arr, colour=arr.ndim == 4)


def shift_image(grey: np.ndarray, dy: int, dx: int) -> np.ndarray:
    """The image content moved by (dy, dx) pixels; the uncovered border repeats the edge pixels."""
    if dy == 0 and dx == 0:
        return grey
    h, w = grey.shape
    py, px = abs(int(dy)), abs(int(dx))
    padded = np.pad(grey, ((py, py), (px, px)), mode="edge")
    return padded[py - dy:py - dy + h, px - dx:px - dx + w]


class FeatureExtractor(Protocol):
    kind: str

    def extract(self, image: np.ndarray) -> np.ndarray: ...
    def extract_many(self, images: np.ndarray) -> np.ndarray: ...
    def observe(self, image: np.ndarray) -> np.ndarray: ...
    def distance(self, observed: np.ndarray, model_features: np.ndarray) -> np.ndarray: ...
    def config(self) -> dict[str, Any]: ...
    def to_arrays(self) -> dict[str, np.ndarray]: ...


def _top_eigh(sym: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The k largest eigenvalues (descending, clipped at 0) and their eigenvectors of a symmetric matrix.

    numpy's full ``eigh`` on purpose: scipy's partial ``eigh(subset_by_index=...)`` is faster but its
    last digits differ between processes here, and experiments must give the same numbers with 1 or 2
    workers."""
    n = sym.shape[0]
    evals, evecs = np.linalg.eigh(sym)
    evals, evecs = evals[n - k:], evecs[:, n - k:]
    order = np.argsort(evals)[::-1]
    return np.maximum(evals[order], 0.0), evecs[:, order]


def _leading_directions(xc: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The k leading eigenvalues of ``xc.T @ xc`` and their unit eigenvectors as rows (k, F), for rows ``xc`` (N, F):
    from the smaller of the Gram matrix (N x N) and the F x F matrix (the economy SVD of ``xc``)."""
    n, f = xc.shape
    if n <= f:
        evals, evecs = _top_eigh(xc @ xc.T, k)
        comps = (xc.T @ evecs).T
        norms = np.linalg.norm(comps, axis=1, keepdims=True)
        return evals, comps / np.where(norms > 0, norms, 1.0)
    evals, evecs = _top_eigh(xc.T @ xc, k)
    return evals, evecs.T


def _fix_signs(comps: np.ndarray) -> np.ndarray:
    """Each row's largest-magnitude entry made positive, so a fit is reproducible."""
    pivot = np.argmax(np.abs(comps), axis=1)
    signs = np.sign(comps[np.arange(comps.shape[0]), pivot])
    return comps * np.where(signs == 0, 1.0, signs)[:, None]


class PCAFeatures:
    """Eigenspace features, Eq. 1: ``c = Phi (f - mu_f)`` with the N_c leading eigenvectors of the
    training images' covariance (one eigenspace from all model images of all classes)."""

    kind = "pca"

    def __init__(self, mean: np.ndarray | None = None, components: np.ndarray | None = None,
                 eigenvalues: np.ndarray | None = None, between_class: int = 0) -> None:
        self.mean = mean  # (H, W)
        self.components = components  # (N_c, H*W), orthonormal rows
        self.eigenvalues = eigenvalues  # (N_c,)
        self.between_class = int(between_class)  # how many of the last rows are between-class directions

    @property
    def fitted(self) -> bool:
        return self.mean is not None and self.components is not None

    @property
    def n_components(self) -> int:
        return 0 if self.components is None else int(self.components.shape[0])

    @property
    def image_shape(self) -> tuple[int, int]:
        if self.mean is None:
            raise RuntimeError("PCAFeatures is not fitted: call fit(images, n_components) first")
        return (int(self.mean.shape[0]), int(self.mean.shape[1]))

    def fit(self, images: np.ndarray | Sequence[np.ndarray], n_components: int) -> PCAFeatures:
        """Fit the eigenspace to N training images (N, H, W) or (N, H, W, 3).

        The N_c leading principal directions come from the eigen-decomposition of the smaller of the
        Gram matrix (N x N) and the pixel covariance, which is equivalent to the economy SVD of the
        mean-subtracted data matrix and fast for N = 1440 images of 64 x 64. Signs are fixed (the
        largest-magnitude entry of each eigenvector is positive) so a fit is reproducible.
        """
        g = _grey_batch(images)
        n, h, w = g.shape
        nc = int(n_components)
        if not 1 <= nc <= min(n - 1, h * w):
            raise ValueError(f"n_components must be in [1, {min(n - 1, h * w)}] for {n} images of {h}x{w}, got "
                             f"{n_components}")
        x = g.reshape(n, h * w)
        mean = x.mean(axis=0)
        evals, comps = _leading_directions(x - mean, nc)
        self.mean = mean.reshape(h, w)
        self.components = np.ascontiguousarray(_fix_signs(comps))
        self.eigenvalues = evals / max(n - 1, 1)
        self.between_class = 0
        return self

    def fit_between_class(self, views: np.ndarray, n_components: int, n_between: int) -> PCAFeatures:
        """An eigenspace that sees what tells the classes apart (beyond the paper; ``n_between = 0`` is :meth:`fit`).

        ``views`` (K, L, H, W): view l of each of the K classes from the same pose. The first
        ``n_components - n_between`` rows are Eq. 1's leading eigenvectors of all K L images; the last
        ``n_between`` are the leading eigenvectors of the between-class deviations at a fixed pose (each image
        minus the mean of the K classes' images of its pose), taken orthogonal to the first rows. Where the
        classes differ in a small item (the figures' quiver and lamp), the leading eigenvectors of all images
        follow the pose and miss it; these rows follow the item. ``eigenvalues`` are the variances of all
        images along every row (Eq. 1's for the first rows)."""
        arr = np.asarray(views)
        if arr.ndim not in (4, 5):
            raise ValueError(f"views must be (K classes, L poses, H, W) or (K, L, H, W, 3), got shape {arr.shape}")
        k, n_views = arr.shape[:2]
        g = _grey_batch(arr.reshape(k * n_views, *arr.shape[2:]))
        h, w = g.shape[1:]
        v = g.reshape(k, n_views, h * w)
        nb, nc = int(n_between), int(n_components)
        if k < 2:
            raise ValueError(f"between-class directions need >= 2 classes, got {k}")
        if not 1 <= nb < nc:
            raise ValueError(f"n_between must be in [1, n_components - 1] = [1, {nc - 1}], got {n_between}")
        self.fit(v.reshape(k * n_views, h, w), nc - nb)
        assert self.components is not None and self.mean is not None
        lead = self.components
        dev = (v - v.mean(axis=0, keepdims=True)).reshape(k * n_views, h * w)
        dev -= (dev @ lead.T) @ lead
        _, between = _leading_directions(dev, nb)
        between = between - (between @ lead.T) @ lead  # orthogonal to the leading rows (round-off)
        between /= np.linalg.norm(between, axis=1, keepdims=True)
        between = _fix_signs(between)
        xc = v.reshape(k * n_views, h * w) - self.mean.reshape(-1)
        assert self.eigenvalues is not None  # the leading rows' variances are fit's; the new rows' are measured
        self.eigenvalues = np.concatenate([self.eigenvalues,
                                           ((xc @ between.T) ** 2).sum(axis=0) / max(k * n_views - 1, 1)])
        self.components = np.ascontiguousarray(np.vstack([lead, between]))
        self.between_class = nb
        return self

    def _check(self, grey: np.ndarray) -> None:
        if not self.fitted:
            raise RuntimeError("PCAFeatures is not fitted: call fit(images, n_components) first")
        if grey.shape[-2:] != self.image_shape:
            raise ValueError(f"image is {grey.shape[-2]}x{grey.shape[-1]} but the eigenspace was fitted to "
                             f"{self.image_shape[0]}x{self.image_shape[1]} images")

    def extract(self, image: np.ndarray) -> np.ndarray:
        """Eq. 1 for one image: (N_c,)."""
        g = to_grey(image)
        self._check(g)
        assert self.components is not None and self.mean is not None
        return self.components @ (g - self.mean).reshape(-1)

    def extract_many(self, images: np.ndarray | Sequence[np.ndarray]) -> np.ndarray:
        g = _grey_batch(images)
        self._check(g)
        assert self.components is not None and self.mean is not None
        return (g - self.mean).reshape(g.shape[0], -1) @ self.components.T

    def reconstruct(self, features: np.ndarray) -> np.ndarray:
        """The image (H, W) that features map back to (mean + Phi^T c)."""
        assert self.components is not None and self.mean is not None
        return self.mean + (np.asarray(features) @ self.components).reshape(self.image_shape)

    observe = extract

    @staticmethod
    def distance(observed: np.ndarray, model_features: np.ndarray) -> np.ndarray:
        """Eq. 2: Euclidean distance of the observed vector to each model vector (..., N_c) -> (...)."""
        return np.linalg.norm(np.asarray(model_features) - np.asarray(observed), axis=-1)

    def config(self) -> dict[str, Any]:
        out = {"type": self.kind, "n_components": self.n_components,
               "image_shape": list(self.image_shape) if self.fitted else None}
        if self.between_class:
            out["between_class_components"] = self.between_class
        return out

    def to_arrays(self) -> dict[str, np.ndarray]:
        if not self.fitted:
            raise RuntimeError("PCAFeatures is not fitted: nothing to save")
        assert self.components is not None and self.mean is not None and self.eigenvalues is not None
        return {"pca_mean": self.mean, "pca_components": self.components, "pca_eigenvalues": self.eigenvalues}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], config: dict[str, Any] | None = None) -> PCAFeatures:
        try:
            return cls(np.asarray(arrays["pca_mean"], dtype=np.float64),
                       np.asarray(arrays["pca_components"], dtype=np.float64),
                       np.asarray(arrays["pca_eigenvalues"], dtype=np.float64),
                       between_class=int((config or {}).get("between_class_components", 0)))
        except KeyError as exc:
            raise ValueError(f"PCA arrays are missing {exc.args[0]!r}") from exc


def johnston_wavelet() -> pywt.Wavelet:
    """The Johnston 8-tap QMF as a pywt filter bank: low-pass h, high-pass g[n] = (-1)^n h[7-n]."""
    h = JOHNSTON_8TAP
    g = np.array([(-1) ** n * h[7 - n] for n in range(8)])
    return pywt.Wavelet("johnston8", filter_bank=(h.tolist(), g.tolist(), h[::-1].tolist(), g[::-1].tolist()))


class WaveletFeatures:
    """Local wavelet features, Eq. 3: per ``block`` x ``block`` subimage a depth-log2(block) analysis
    with the Johnston 8-tap QMF (periodization, 8 -> 4 -> 2 -> 1) gives the low-pass coefficient l and
    three high-pass coefficients h0..h2 of the last level; the feature is
    ``(ln|l|, ln(|h0| + |h1| + |h2|))`` with both arguments floored at ``epsilon``.

    The analysis is separable and linear, so the last-level coefficients are ``a^T B a``, ``a^T B d``,
    ``d^T B a`` and ``d^T B d`` for the cascaded low-/high-pass row vectors a, d (computed once with
    pywt); all blocks of an image are done in one tensor contraction. Images are cropped to a whole
    number of blocks (from the top-left corner). ``shifts`` (dy, dx) pixels are the translations of the
    observed image tried in Eq. 4's best-fit search; (0, 0) alone means no search.

    Eq. 4 departs from the paper by default: each block's distance is clipped to
    [``distance_floor``, ``distance_cap``] = [0.05, 0.5] before the geometric mean. The floor stops
    exactly matching (background) blocks from dominating the mean (uniform-background one-view rate
    0.25 -> 0.93 on objects10); the cap makes a block that does not match count the same whatever is in it,
    so clutter in the observation cannot outweigh the object (mild/heavy clutter 0.40/0.38 -> 0.55/0.53).
    ``distance_floor=1e-12, distance_cap=None`` is the paper's Eq. 4 (and what a model file without these
    entries in its extractor config was built with).
    """

    kind = "wavelet"

    def __init__(self, shifts: Sequence[tuple[int, int]] = ((0, 0),), block: int = 8, epsilon: float = 1e-6,
                 distance_floor: float = DEFAULT_DISTANCE_FLOOR,
                 distance_cap: float | None = DEFAULT_DISTANCE_CAP) -> None:
        self.block = int(block)
        if not (np.isfinite(distance_floor) and distance_floor > 0):
            raise ValueError(f"distance_floor must be > 0 (the smallest per-block distance), got {distance_floor}")
        self.distance_floor = float(distance_floor)
        cap = np.inf if distance_cap is None else float(distance_cap)
        if not (cap > self.distance_floor):  # also rejects NaN
            raise ValueError(f"distance_cap must be > distance_floor ({self.distance_floor:g}) or None (no cap), "
                             f"got {distance_cap}")
        self.distance_cap = cap
        depth = np.log2(self.block)
        if self.block < 2 or depth != int(depth):
            raise ValueError(f"block must be a power of two >= 2 pixels, got {block}")
        self.depth = int(depth)
        self.shifts = tuple((int(dy), int(dx)) for dy, dx in shifts)
        if not self.shifts:
            raise ValueError("shifts must contain at least one (dy, dx), e.g. ((0, 0),)")
        if not epsilon > 0:
            raise ValueError(f"epsilon must be > 0, got {epsilon}")
        self.epsilon = float(epsilon)
        self.wavelet = johnston_wavelet()
        eye = np.eye(self.block)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # pywt warns that the level exceeds the filter's "max level"
            coeffs = pywt.wavedec(eye, self.wavelet, mode="periodization", level=self.depth, axis=-1)
        self._a = coeffs[0][:, 0].copy()  # (block,) cascaded low-pass functional
        self._d = coeffs[1][:, 0].copy()  # (block,) last-level high-pass functional
        self._split_src: np.ndarray | None = None
        self._split: tuple[np.ndarray, np.ndarray] = (np.empty((0, 0), np.float32), np.empty((0, 0), np.float32))

    def _blocks(self, grey: np.ndarray) -> np.ndarray:
        h, w = grey.shape[-2:]
        b = self.block
        nh, nw = h // b, w // b
        if nh == 0 or nw == 0:
            raise ValueError(f"image {h}x{w} is smaller than one {b}x{b} subimage")
        g = grey[..., :nh * b, :nw * b]
        g = g.reshape(*grey.shape[:-2], nh, b, nw, b)
        return g

    def coefficients(self, grey: np.ndarray) -> np.ndarray:
        """Last-level (l, h0, h1, h2) per block, shape (..., n_blocks, 4), of grey images (..., H, W)."""
        blk = self._blocks(grey)  # (..., nh, b, nw, b)
        a, d = self._a, self._d
        rows_a = np.einsum("...ibjc,b->...ijc", blk, a)
        rows_d = np.einsum("...ibjc,b->...ijc", blk, d)
        out = np.stack([rows_a @ a, rows_a @ d, rows_d @ a, rows_d @ d], axis=-1)  # (..., nh, nw, 4)
        return out.reshape(*out.shape[:-3], -1, 4)

    def _features_from_grey(self, grey: np.ndarray) -> np.ndarray:
        c = self.coefficients(grey)
        eps = self.epsilon
        low = np.log(np.maximum(np.abs(c[..., 0]), eps))
        high = np.log(np.maximum(np.abs(c[..., 1:]).sum(axis=-1), eps))
        return np.stack([low, high], axis=-1)

    def extract(self, image: np.ndarray) -> np.ndarray:
        """Eq. 3 for every subimage of the unshifted image: (n_blocks, 2)."""
        return self._features_from_grey(to_grey(image))

    def extract_many(self, images: np.ndarray | Sequence[np.ndarray]) -> np.ndarray:
        return self._features_from_grey(_grey_batch(images))

    def observe(self, image: np.ndarray) -> np.ndarray:
        """Features of every shifted copy of the image: (n_shifts, n_blocks, 2)."""
        g = to_grey(image)
        return self._features_from_grey(np.stack([shift_image(g, dy, dx) for dy, dx in self.shifts]))

    @staticmethod
    def block_distance(a: np.ndarray, b: np.ndarray, floor: float = LEGACY_DISTANCE_FLOOR,
                       cap: float | None = None) -> np.ndarray:
        """Eq. 4 without the search: geometric mean over blocks of the per-block Euclidean distance.
        a, b broadcast to (..., n_blocks, 2); each block distance is clipped to [floor, cap] before the log.

        The floor matters: blocks that match exactly (a uniform background, identical in model and view)
        would otherwise give log(1e-12) and dominate the geometric mean, so the distance would count
        matching background blocks instead of measuring the object. A floor at the distance image
        noise causes (e.g. 0.05) makes such blocks neutral. The cap bounds what one block can add: a
        block covered by clutter in the observation (or by another object) counts as "does not match",
        by the same amount whatever it shows, instead of by how different the clutter happens to be."""
        d2 = np.sum(np.square(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)), axis=-1)
        hi = np.inf if cap is None else float(cap) ** 2
        return np.exp(0.5 * np.mean(np.log(np.clip(d2, float(floor) ** 2, hi)), axis=-1))

    def _split_model(self, mf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The model features as two contiguous float32 (L, W) planes; kept for the last array seen (the
        likelihood passes the same model array at every step)."""
        if self._split_src is not mf:
            flat = mf.reshape(-1, *mf.shape[-2:]).astype(np.float32)
            self._split = (np.ascontiguousarray(flat[..., 0]), np.ascontiguousarray(flat[..., 1]))
            self._split_src = mf
        return self._split

    def distance(self, observed: np.ndarray, model_features: np.ndarray) -> np.ndarray:
        """Eq. 4 with the best fit over shifts: observed (n_shifts, n_blocks, 2) or (n_blocks, 2),
        model features (..., n_blocks, 2) -> (...). Per-block distances are clipped to
        [distance_floor, distance_cap] (see ``block_distance``). With a shift search the block distances
        are computed in float32 in chunks of model views (memory bounded, about 5 x faster than float64;
        the result differs from ``block_distance`` by float32 rounding, relative 1e-6)."""
        obs = np.asarray(observed, dtype=np.float64)
        mf = np.asarray(model_features)
        cap = None if not np.isfinite(self.distance_cap) else self.distance_cap
        if obs.ndim == 2:
            return self.block_distance(obs, mf, self.distance_floor, cap)
        if obs.ndim != 3 or obs.shape[-2:] != mf.shape[-2:]:
            raise ValueError(f"observed features must have shape (n_shifts, {mf.shape[-2]}, 2) or "
                             f"({mf.shape[-2]}, 2) like the model's, got {obs.shape}")
        lead = mf.shape[:-2]
        m0, m1 = self._split_model(mf)  # (L, W) each
        o0 = np.ascontiguousarray(obs[..., 0], dtype=np.float32)[None]  # (1, S, W)
        o1 = np.ascontiguousarray(obs[..., 1], dtype=np.float32)[None]
        n_s, n_b = obs.shape[0], obs.shape[1]
        lo2 = np.float32(self.distance_floor ** 2)
        hi2 = np.float32(np.inf if cap is None else cap ** 2)
        chunk = max(1, int(400_000 // max(1, n_s * n_b)))  # about 1.6 MB per temporary: stays in cache
        out = np.empty(m0.shape[0])
        for start in range(0, m0.shape[0], chunk):
            a = m0[start:start + chunk, None, :] - o0  # (l, S, W)
            np.square(a, out=a)
            b = m1[start:start + chunk, None, :] - o1
            np.square(b, out=b)
            a += b
            np.clip(a, lo2, hi2, out=a)
            np.log(a, out=a)
            out[start:start + chunk] = a.sum(axis=-1, dtype=np.float64).min(axis=1)
        return np.exp(out * (0.5 / n_b)).reshape(lead)

    def config(self) -> dict[str, Any]:
        out = {"type": self.kind, "block": self.block, "depth": self.depth, "epsilon": self.epsilon,
               "shifts": [list(s) for s in self.shifts], "filter": "johnston8",
               "lowpass": JOHNSTON_8TAP.tolist()}
        # Eq. 4 as it was (floor 1e-12, no cap) keeps the config (and model checksums) it always had
        if self.distance_floor != LEGACY_DISTANCE_FLOOR:
            out["distance_floor"] = self.distance_floor
        if np.isfinite(self.distance_cap):
            out["distance_cap"] = self.distance_cap
        return out

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], config: dict[str, Any] | None = None) -> WaveletFeatures:
        cfg = config or {}
        return cls(shifts=[tuple(s) for s in cfg.get("shifts", [[0, 0]])], block=int(cfg.get("block", 8)),
                   epsilon=float(cfg.get("epsilon", 1e-6)),
                   # a config without these entries was saved by code that had neither: Eq. 4 as it was
                   distance_floor=float(cfg.get("distance_floor", LEGACY_DISTANCE_FLOOR)),
                   distance_cap=cfg.get("distance_cap"))


def extractor_from_config(config: dict[str, Any], arrays: dict[str, np.ndarray]) -> PCAFeatures | WaveletFeatures:
    """Rebuild an extractor from its ``config()`` and ``to_arrays()``."""
    kind = config.get("type")
    if kind == "pca":
        return PCAFeatures.from_arrays(arrays, config)
    if kind == "wavelet":
        return WaveletFeatures.from_arrays(arrays, config)
    raise ValueError(f"unknown feature extractor type {kind!r}; known: 'pca', 'wavelet'")
