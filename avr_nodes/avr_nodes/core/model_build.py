"""Building the object model (paper 2.2, 3.3): render the model views, extract features, estimate the Eq. 6
view statistics. What it builds is ``core.model.ObjectModel``.

How to build is one frozen :class:`ModelBuildSettings` (extractor, eigenspace size, the noisy copies and how
their statistics are estimated, the caller's settings that enter the checksum); :func:`build_model` renders
and estimates with them, :func:`build_inputs` gives the inputs (and so the checksum) a build with them records,
without building.
"""
from __future__ import annotations

import dataclasses
import logging
import os
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .features import PCAFeatures, WaveletFeatures, to_grey
from .files import write_npz
from .model import ObjectModel, model_checksum, model_inputs
from .progress import bar as progress_bar
from .types import PoseSpace

__all__ = ["GridCoverageError", "ModelBuildSettings", "build_inputs", "build_model", "grid_poses", "views_on_grid"]

log = logging.getLogger(__name__)

_FULL_COVARIANCE_MAX_DIM = 64

Extractor = PCAFeatures | WaveletFeatures


@dataclass(frozen=True)
class ModelBuildSettings:
    """How a model is built (every field enters the model's inputs and checksum).

    ``extractor``: "pca" (an eigenspace with ``n_components`` is fitted to all model images), "wavelet", or an
    extractor instance (an unfitted ``PCAFeatures`` is fitted by the build). Statistics (Eq. 6, ``n_noisy > 0``):
    ``n_noisy`` copies of each model image, each shifted by up to ``max_shift`` pixels (uniform integers) and
    with Gaussian noise of ``noise_sigma`` (intensity, images in [0, 1]); ``covariance`` "full", "diag" or
    "auto" (full up to 64 feature dims), regularised by adding ``regularisation`` x (mean variance) + 1e-9 to
    the diagonal. ``checksum_settings`` (render or scenario settings, JSON-able) enter the checksum.

    What the statistics cover (see docs in ``core.likelihood``): an observation is taken at a continuous
    pose, and Eq. 7 scores it against the neighbouring grid views, so each view's density must also
    cover the appearance change within half a grid step. ``pose_jitter`` (grid steps, default 0.5,
    0 = off) draws each copy from a pose off the grid point by U(-pose_jitter, pose_jitter) steps per
    axis, rendered approximately as the linear/bilinear blend with the neighbouring views (no extra
    renders). ``pooling`` in [0, 1] (default 0 = off) shrinks each view's covariance towards the pooled
    within-view covariance of all views, ``(1 - pooling) S_view + pooling S_pooled``: a robustness margin
    for observations that differ from the model renders more than the copies do (another renderer, a
    cluttered scene); it makes views that hardly change (an imprint-free cup) more ambiguous, at the
    cost of slower recognition (cups, measured: 0.05 -> random-move mean views 3.1 -> 3.8).
    ``common_perturbations`` (default True): view v of every class gets the same perturbations (jitter,
    shifts, noise draws), so classes that look the same from a pose get the same statistics there and
    an uninformative view leaves them equal, instead of being told apart by the sampling noise of their
    covariance estimates (the main cause of the wrong-certain cups episodes).
    ``pose_jitter=0, pooling=0, common_perturbations=False`` is the earlier estimate.
    ``between_class_components`` (pca only, default 0 = Eq. 1 as in the paper): that many of the
    ``n_components`` rows are between-class directions (``PCAFeatures.fit_between_class``).
    """

    extractor: str | Extractor = "pca"
    n_components: int = 10
    n_noisy: int = 0
    noise_sigma: float = 0.02
    max_shift: int = 1
    covariance: str = "auto"
    regularisation: float = 1e-3
    pose_jitter: float = 0.5
    pooling: float = 0.0
    common_perturbations: bool = True
    between_class_components: int = 0
    checksum_settings: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.pose_jitter) and 0.0 <= self.pose_jitter <= 1.0):
            raise ValueError(f"pose_jitter must be in [0, 1] grid steps (0 = off, 0.5 = half a step), "
                             f"got {self.pose_jitter}")
        if not (np.isfinite(self.pooling) and 0.0 <= self.pooling <= 1.0):
            raise ValueError(f"pooling must be in [0, 1] (0 = per-view covariance, 1 = one pooled covariance), "
                             f"got {self.pooling}")
        if isinstance(self.extractor, str) and self.extractor not in ("pca", "wavelet"):
            raise ValueError(f"extractor must be 'pca', 'wavelet' or an extractor instance, got {self.extractor!r}")
        if int(self.n_noisy) < 0 or (0 < int(self.n_noisy) < 2):
            raise ValueError(f"n_noisy must be 0 (no statistics) or >= 2 copies per view, got {self.n_noisy}")
        nb = int(self.between_class_components)
        if nb and (self.extractor == "wavelet" or isinstance(self.extractor, WaveletFeatures)):
            raise ValueError("between_class_components needs the pca extractor (0 for wavelet features)")
        if nb and not 0 < nb < int(self.n_components):
            raise ValueError(f"between_class_components must be 0 or in [1, n_components - 1] = "
                             f"[1, {int(self.n_components) - 1}], got {self.between_class_components}")
        if self.covariance not in ("auto", "full", "diag"):
            raise ValueError(f"covariance must be 'auto', 'full' or 'diag', got {self.covariance!r}")

    def new_extractor(self) -> Extractor:
        """The extractor instance the build uses (a new one for a name, the given instance otherwise)."""
        if isinstance(self.extractor, str):
            return PCAFeatures() if self.extractor == "pca" else WaveletFeatures()
        return self.extractor

    def with_changes(self, **changes: Any) -> ModelBuildSettings:
        """A copy with some fields changed (unknown names are an error)."""
        known = {f.name for f in dataclasses.fields(self)}
        bad = sorted(set(changes) - known)
        if bad:
            raise TypeError(f"unknown model build setting(s) {', '.join(bad)}; known: {', '.join(sorted(known))}")
        return dataclasses.replace(self, **changes)


def build_inputs(class_names: Sequence[str], space: PoseSpace, azimuths: Sequence[float] | np.ndarray,
                 elevations: Sequence[float] | np.ndarray | None, settings: ModelBuildSettings,
                 seed: int | None = None, extractor: Extractor | None = None) -> dict[str, Any]:
    """The inputs (``core.model.model_inputs``) that ``build_model`` with these settings records, without
    building: compare them with a model file's before using it (``ObjectModel.load(path, expected_inputs=...)``).
    ``extractor``: the instance the build uses (default ``settings.new_extractor()``)."""
    ext = settings.new_extractor() if extractor is None else extractor
    s = settings
    spec = _spec(ext, s.n_components, s.between_class_components)
    return model_inputs(class_names, space, azimuths, elevations, spec, s.n_noisy, s.noise_sigma, s.max_shift, seed,
                        s.checksum_settings, pose_jitter=s.pose_jitter, pooling=s.pooling, covariance=s.covariance,
                        regularisation=s.regularisation, common_perturbations=s.common_perturbations)


def _spec(extractor: Extractor, n_components: int, between_class: int = 0) -> dict[str, Any]:
    if isinstance(extractor, PCAFeatures):
        fitted = extractor.fitted
        out: dict[str, Any] = {"type": "pca", "n_components": int(extractor.n_components if fitted else n_components)}
        nb = extractor.between_class if fitted else int(between_class)
        if nb:  # only when used: the keys of the paper's eigenspace are unchanged
            out["between_class_components"] = nb
        return out
    return extractor.config()


def _shift_and_noise(base: np.ndarray, noise_sigma: float, max_shift: int, rng: np.random.Generator) -> np.ndarray:
    """Move each image of ``base`` (n, H, W) by uniform integer shifts in [-max_shift, max_shift] per axis
    (edge pixels repeated, as ``features.shift_image``) and add Gaussian noise of noise_sigma."""
    n, h, w = base.shape
    if max_shift > 0:
        d = rng.integers(-max_shift, max_shift + 1, (n, 2))
        rows = np.clip(np.arange(h)[None, :] - d[:, :1], 0, h - 1)
        cols = np.clip(np.arange(w)[None, :] - d[:, 1:], 0, w - 1)
        out = base[np.arange(n)[:, None, None], rows[:, :, None], cols[:, None, :]]
    else:
        out = base
    if noise_sigma > 0:
        out = out + noise_sigma * rng.standard_normal(out.shape, dtype=np.float32)
    return out


def _noisy_copies(grey: np.ndarray, n: int, noise_sigma: float, max_shift: int,
                  rng: np.random.Generator) -> np.ndarray:
    """n copies of a grey image, each moved by uniform integer shifts in [-max_shift, max_shift]
    (edge pixels repeated, as ``features.shift_image``) plus Gaussian noise of noise_sigma."""
    return _shift_and_noise(np.repeat(grey[None], n, axis=0), noise_sigma, max_shift, rng)


def _grid_neighbours(view_shape: tuple[int, ...]) -> tuple[np.ndarray, ...]:
    """Per flat view index: (az_prev, az_next, el_prev, el_next) flat indices of the neighbouring grid
    views (azimuth circular; -1 where the elevation grid ends)."""
    n_az = view_shape[0]
    n_el = view_shape[1] if len(view_shape) == 2 else 1
    ii, jj = np.meshgrid(np.arange(n_az), np.arange(n_el), indexing="ij")
    i, j = ii.ravel(), jj.ravel()
    az_prev = ((i - 1) % n_az) * n_el + j
    az_next = ((i + 1) % n_az) * n_el + j
    el_prev = np.where(j > 0, i * n_el + j - 1, -1)
    el_next = np.where(j < n_el - 1, i * n_el + j + 1, -1)
    return az_prev, az_next, el_prev, el_next


def _pose_jittered(views: np.ndarray, v: int, jitter: float, nb: tuple[np.ndarray, ...],
                   u: np.ndarray) -> np.ndarray:
    """Images of view v (of one class's views (L, H, W)) as seen from poses off the grid point by
    t = jitter * (2u - 1) grid steps per axis (u (n, 2) uniform in [0, 1)): linear (1-D) / bilinear (2-D)
    blends with the neighbouring views, the view interpolation of Eq. 7 done in image space. At the
    elevation edges the jitter points into the grid (poses lie inside the band)."""
    az_prev, az_next, el_prev, el_next = nb
    ta = jitter * (2.0 * u[:, 0] - 1.0)
    if az_prev[v] == v:  # a single azimuth: nothing to blend with
        ta = np.zeros_like(ta)
    pa = np.where(ta >= 0, az_next[v], az_prev[v])
    wa = np.abs(ta)[:, None, None]
    out = (1.0 - wa) * views[v] + wa * views[pa]
    if el_prev[v] >= 0 or el_next[v] >= 0:
        te = jitter * (2.0 * u[:, 1] - 1.0)
        if el_prev[v] < 0:
            te = np.abs(te)
        elif el_next[v] < 0:
            te = -np.abs(te)
        pe = np.where(te >= 0, el_next[v], el_prev[v])
        # the diagonal neighbour: the azimuth partner of the elevation partner (same azimuth step)
        pae = np.where(ta >= 0, az_next[pe], az_prev[pe])
        we = np.abs(te)[:, None, None]
        out = (1.0 - we) * out + we * ((1.0 - wa) * views[pe] + wa * views[pae])
    return out


def _perturbed_copies(grey: np.ndarray, u_view: int, n: int, noise_sigma: float, max_shift: int, jitter: float,
                      nb: tuple[np.ndarray, ...], rng: np.random.Generator) -> np.ndarray:
    """The n perturbed copies of view ``u_view`` of every class, (K, n, H, W), with the SAME perturbations
    (pose jitter, shifts, noise) for every class (common random numbers)."""
    k = grey.shape[0]
    h, w = grey.shape[2:]
    u = rng.random((n, 2))
    if jitter > 0:
        base = np.stack([_pose_jittered(grey[c], u_view, jitter, nb, u) for c in range(k)])
    else:
        base = np.repeat(grey[:, u_view][:, None], n, axis=1)
    if max_shift > 0:
        d = rng.integers(-max_shift, max_shift + 1, (n, 2))
        m = int(max_shift)
        padded = np.pad(base, ((0, 0), (0, 0), (m, m), (m, m)), mode="edge")  # edge pixels repeated
        base = np.empty_like(base)
        for i, (dy, dx) in enumerate(d):
            base[:, i] = padded[:, i, m - dy:m - dy + h, m - dx:m - dx + w]
    if noise_sigma > 0:
        base = base + noise_sigma * rng.standard_normal((n, h, w), dtype=np.float32)[None]
    return base


def build_model(render: Callable[[str, np.ndarray], np.ndarray], class_names: Sequence[str], space: PoseSpace,
                azimuths: Sequence[float] | np.ndarray, elevations: Sequence[float] | np.ndarray | None = None,
                *, settings: ModelBuildSettings | None = None, rng: np.random.Generator | int | None = None,
                progress: bool = True, partial: str | os.PathLike[str] | None = None,
                **changes: Any) -> ObjectModel:
    """Render every model view, extract its features and (``n_noisy > 0``) the Eq. 6 statistics.

    ``render(class_name, pose) -> image`` (uint8). ``settings``: how to build (default
    ``ModelBuildSettings()``); ``changes`` are fields of it to change for this build (e.g.
    ``n_components=6``). ``rng``: the seed (an int, recorded in the inputs) or Generator of the
    noisy copies. ``partial``: a file that keeps the views rendered so far when the build is
    interrupted (Ctrl-C, SIGTERM, an error): the next build with the same inputs resumes after them
    (the model is the same as an uninterrupted build's); one with other inputs discards the file; a
    finished build removes it.
    """
    s = settings or ModelBuildSettings()
    if changes:
        s = s.with_changes(**changes)
    names = tuple(class_names)
    if not names:
        raise ValueError("class_names must name at least one class")
    seed = rng if isinstance(rng, int) else None
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    ext = s.new_extractor()
    az = np.asarray(azimuths, dtype=np.float64)
    el = None if elevations is None else np.asarray(elevations, dtype=np.float64)
    poses = grid_poses(space, az, el)
    inputs = build_inputs(names, space, az, el, s, seed, extractor=ext)
    view_shape = (az.size,) if space.dims == 1 else (az.size, el.size)  # type: ignore[union-attr]
    key = model_checksum(inputs)
    # per class: the views rendered before
    done = load_partial(partial, key, len(names), len(poses))
    try:
        classes = progress_bar(names, enabled=progress, desc="model views", unit="class")
        for c, name in enumerate(classes):
            for p in poses[len(done[c]):]:
                done[c].append(to_grey(render(name, p)))
    except BaseException:  # Ctrl-C, SIGTERM (SystemExit), an error: keep the views for the next build
        if partial is not None and any(done):
            save_partial(partial, key, done)
            log.warning("model build interrupted after %d of %d views; they are kept in %s for the "
                        "next build", sum(map(len, done)), len(names) * len(poses), partial)
        raise
    grey = np.stack([np.stack(views) for views in done])  # (K, L, H, W)
    if partial is not None:
        Path(partial).unlink(missing_ok=True)
    k, n_views = grey.shape[:2]
    if isinstance(ext, PCAFeatures) and not ext.fitted:
        if s.between_class_components:
            ext.fit_between_class(grey, s.n_components, s.between_class_components)
        else:
            ext.fit(grey.reshape(k * n_views, *grey.shape[2:]), s.n_components)
    feats = ext.extract_many(grey.reshape(k * n_views, *grey.shape[2:]))
    fshape = feats.shape[1:]
    features = feats.reshape(k, *view_shape, *fshape)
    stat_mean = stat_cov = None
    cov_kind = "none"
    if s.n_noisy:
        stat_mean, stat_cov, cov_kind = _view_statistics(grey, ext, view_shape, int(np.prod(fshape)), s, gen,
                                                         progress)
    return ObjectModel(class_names=names, space=space, azimuths=az, elevations=el, features=features,
                       extractor_config=ext.config(), extractor_arrays=ext.to_arrays(), stat_mean=stat_mean,
                       stat_cov=stat_cov, covariance=cov_kind, inputs=inputs, checksum=key)


#: the format of a partial build's file (:func:`save_partial`); another version is discarded, never
#: read
PARTIAL_FORMAT = 1


def save_partial(path: str | os.PathLike[str], key: str,
                 done: Sequence[Sequence[np.ndarray]]) -> Path:
    """Write the views rendered so far (``done``: per class, in grid order) to ``path`` atomically,
    with the format version and ``key`` (the checksum of the build's inputs)."""
    views = [v for views in done for v in views]
    return write_npz(path, {"format_version": np.array(PARTIAL_FORMAT), "key": np.array(key),
                            "counts": np.array([len(v) for v in done], dtype=np.int64),
                            "views": np.stack(views)}, what="partial model build")


def load_partial(path: str | os.PathLike[str] | None, key: str, n_classes: int,
                 n_views: int) -> list[list[np.ndarray]]:
    """The views a build with the inputs ``key`` kept when it was interrupted (per class, in grid
    order); none when there is no such file. A file of another format or inputs (other settings), or
    one that does not read, is removed and the build starts anew."""
    done: list[list[np.ndarray]] = [[] for _ in range(n_classes)]
    if path is None or not Path(path).is_file():
        return done
    try:
        with np.load(path, allow_pickle=False) as z:
            counts = z["counts"]
            same = (int(z["format_version"]) == PARTIAL_FORMAT and str(z["key"]) == key
                    and counts.shape == (n_classes,)
                    and bool(np.all((counts >= 0) & (counts <= n_views))))
            views = z["views"] if same else None
    except (OSError, ValueError, KeyError, zipfile.BadZipFile):
        same, views = False, None
    if not same or views is None or len(views) != int(counts.sum()):
        log.info("discarding %s: views of another model build (other settings or format)", path)
        Path(path).unlink(missing_ok=True)
        return done
    start = 0
    for c, n in enumerate(int(n) for n in counts):
        done[c] = list(views[start:start + n])
        start += n
    log.info("resuming the model build: %d view(s) rendered before are kept from %s", start, path)
    return done


def _view_statistics(grey: np.ndarray, ext: Extractor, view_shape: tuple[int, ...], f_dim: int,
                     s: ModelBuildSettings, gen: np.random.Generator,
                     progress: bool) -> tuple[np.ndarray, np.ndarray, str]:
    """The Eq. 6 statistics of every view of the grey model images (K, L, H, W): mean (K, *view_shape, F),
    covariance (K, *view_shape, F, F) or (K, *view_shape, F), and the covariance kind."""
    n_noisy, noise_sigma, max_shift, pooling = s.n_noisy, s.noise_sigma, s.max_shift, s.pooling
    k, n_views = grey.shape[:2]
    cov_kind = s.covariance if s.covariance != "auto" else ("full" if f_dim <= _FULL_COVARIANCE_MAX_DIM else "diag")
    if cov_kind == "full" and n_noisy < 2 * f_dim and pooling == 0:
        log.warning("n_noisy=%d copies per view estimate a full %dx%d covariance poorly (rank <= %d): its small "
                    "eigenvalues are underestimated and the likelihood is overconfident; use n_noisy >= %d "
                    "(measured on the cups: 10 copies for N_c = 10 gave wrong-certain episodes, 30 none) or "
                    "pooling > 0", n_noisy, f_dim, f_dim, n_noisy - 1, 3 * f_dim)
    means = np.empty((k * n_views, f_dim))
    covs = np.empty((k * n_views, f_dim, f_dim)) if cov_kind == "full" else np.empty((k * n_views, f_dim))
    flat = grey.reshape(k * n_views, *grey.shape[2:])
    nb = _grid_neighbours(view_shape)

    def add(v: int, copies: np.ndarray | None = None, feats: np.ndarray | None = None) -> None:
        if feats is None:
            assert copies is not None
            feats = ext.extract_many(copies)
        c = feats
        c = c.reshape(int(n_noisy), f_dim)
        means[v] = c.mean(axis=0)
        xc = c - means[v]
        covs[v] = xc.T @ xc / (n_noisy - 1) if cov_kind == "full" else (xc * xc).sum(axis=0) / (n_noisy - 1)

    if s.common_perturbations:
        for u_view in progress_bar(range(n_views), enabled=progress, desc="view statistics", unit="view"):
            per_class = _perturbed_copies(grey, u_view, int(n_noisy), noise_sigma, max_shift, float(s.pose_jitter),
                                          nb, gen)
            feats_all = ext.extract_many(per_class.reshape(k * int(n_noisy), *per_class.shape[2:]))
            feats_all = feats_all.reshape(k, int(n_noisy), -1)
            for c in range(k):
                add(c * n_views + u_view, feats=feats_all[c])
    else:  # independent perturbations per class and view (the estimate of statistics_version 1)
        for v in progress_bar(range(k * n_views), enabled=progress, desc="view statistics", unit="view"):
            if s.pose_jitter > 0:
                u = gen.random((int(n_noisy), 2))
                base = _pose_jittered(grey[v // n_views], v % n_views, float(s.pose_jitter), nb, u)
                add(v, _shift_and_noise(base, noise_sigma, max_shift, gen))
            else:
                add(v, _noisy_copies(flat[v], int(n_noisy), noise_sigma, max_shift, gen))
    if pooling > 0:
        covs = (1.0 - pooling) * covs + pooling * covs.mean(axis=0)
    var = np.diagonal(covs, axis1=1, axis2=2) if cov_kind == "full" else covs
    ridge = s.regularisation * var.mean(axis=1) + 1e-9  # per view, as before
    if cov_kind == "full":
        covs[:, np.arange(f_dim), np.arange(f_dim)] += ridge[:, None]
    else:
        covs = covs + ridge[:, None]
    return means.reshape(k, *view_shape, f_dim), covs.reshape(k, *view_shape, *covs.shape[1:]), cov_kind


def grid_poses(space: PoseSpace, azimuths: Sequence[float] | np.ndarray,
               elevations: Sequence[float] | np.ndarray | None) -> np.ndarray:
    """The model grid's poses in the order of the model views: (L, 1) azimuths, or (L_h * L_v, 2) azimuth-major."""
    az = np.asarray(azimuths, dtype=np.float64)
    if space.dims == 1:
        return az[:, None]
    if elevations is None:
        raise ValueError("a 2-D pose space needs the model's elevation list")
    a2, e2 = np.meshgrid(az, np.asarray(elevations, dtype=np.float64), indexing="ij")
    return np.column_stack([a2.ravel(), e2.ravel()])


class GridCoverageError(ValueError):
    """Recorded views that leave grid points of the model without a view (the message lists them)."""


def _runs(values: Sequence[float]) -> str:
    return ", ".join(f"{v:g}" for v in values[:12]) + (f", ... ({len(values)} in all)" if len(values) > 12 else "")


def views_on_grid(views: Sequence[tuple[str, np.ndarray, np.ndarray]], class_names: Sequence[str], space: PoseSpace,
                  azimuths: Sequence[float] | np.ndarray, elevations: Sequence[float] | np.ndarray | None,
                  tolerance: float = 0.5) -> Callable[[str, np.ndarray], np.ndarray]:
    """Recorded views ``(class name, reached pose, image)`` onto the model grid (paper 2.2: the model is built
    from recorded images): each grid point gets the recorded view of its class nearest to it, within
    ``tolerance`` grid steps per axis. Returns ``render(class_name, grid_pose) -> image`` for :func:`build_model`,
    which then estimates the Eq. 6 statistics exactly as for rendered views. Raises GridCoverageError listing,
    per class, the grid points without a view (and views of unknown classes)."""
    names = tuple(class_names)
    az = np.asarray(azimuths, dtype=np.float64)
    el = None if elevations is None else np.asarray(elevations, dtype=np.float64)
    poses = grid_poses(space, az, el)
    az_step = 360.0 / az.size
    el_step = float(el[1] - el[0]) if el is not None and el.size > 1 else 1.0
    best: dict[tuple[str, int], tuple[float, np.ndarray]] = {}
    unknown = sorted({c for c, _, _ in views if c not in names})
    if unknown:
        raise GridCoverageError(f"recorded views of class(es) {', '.join(unknown)} that the scenario does not have "
                                f"(its classes: {', '.join(names)})")
    for cname, pose, image in views:
        q = np.asarray(pose, dtype=np.float64).reshape(-1)
        d_az = np.abs((poses[:, 0] - q[0] + 180.0) % 360.0 - 180.0) / az_step
        dist = d_az if space.dims == 1 else np.maximum(d_az, np.abs(poses[:, 1] - q[1]) / el_step)
        i = int(np.argmin(dist))
        if dist[i] <= tolerance and ((cname, i) not in best or dist[i] < best[(cname, i)][0]):
            best[(cname, i)] = (float(dist[i]), np.asarray(image))
    gaps = []
    for cname in names:
        missing = [i for i in range(len(poses)) if (cname, i) not in best]
        if missing:
            where = [float(poses[i, 0]) for i in missing] if space.dims == 1 else []
            text = _runs(where) if space.dims == 1 else ", ".join(
                f"({poses[i, 0]:g}, {poses[i, 1]:g})" for i in missing[:12]) + (
                f", ... ({len(missing)} in all)" if len(missing) > 12 else "")
            gaps.append(f"class {cname}: {len(missing)} of {len(poses)} grid views missing at "
                        f"{'azimuth' if space.dims == 1 else '(azimuth, elevation)'} {text}")
    if gaps:
        raise GridCoverageError("the recorded views do not cover the model grid (within half a grid step): "
                                + "; ".join(gaps) + ". Record the missing views (teach resumes where it stopped)")
    index = {tuple(np.round(p, 9)): i for i, p in enumerate(poses)}

    def render(class_name: str, pose: np.ndarray) -> np.ndarray:
        return best[(class_name, index[tuple(np.round(np.asarray(pose, dtype=np.float64).reshape(-1), 9))])][1]

    return render
