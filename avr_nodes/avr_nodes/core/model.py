"""The object model (paper 2.2, 3.3): per class, the features of L model views on a pose grid.

1-D: L = L_h views on the azimuth circle; 2-D: L = L_h x L_v views on an azimuth x elevation grid.
For the Gaussian likelihood (Eq. 6) every view also carries the mean and (regularised) covariance of
the features of n noisy, shifted copies of its image.

Saved as ``.npz`` (``allow_pickle=False``) with a ``format_version`` and a checksum of the inputs
(object set, pose grid, extractor, noise settings, caller's render/scenario settings): a stale model
raises ``ModelMismatchError`` instead of being used silently. A missing, corrupt or wrong-version
file raises ``ModelFileError``. ``save`` never overwrites an existing file unless asked to.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from .features import PCAFeatures, WaveletFeatures, extractor_from_config, to_grey
from .types import PoseSpace

__all__ = ["FORMAT_VERSION", "ModelError", "ModelFileError", "ModelMismatchError", "ObjectModel", "build_model",
           "model_checksum", "model_inputs"]

log = logging.getLogger(__name__)

FORMAT_VERSION = 1
# Version of how the Eq. 6 view statistics are estimated (in the checksum: a model built by older code
# is rebuilt, not silently used). 2: copies also pose-jittered, the same perturbations for every class at a
# view, per-view covariance shrunk towards the pooled one.
STATISTICS_VERSION = 2
_FULL_COVARIANCE_MAX_DIM = 64


class ModelError(Exception):
    """Base class of object-model errors."""


class ModelFileError(ModelError):
    """The model file is missing, unreadable, corrupt or of another format version."""


class ModelMismatchError(ModelError):
    """The model file was built for other inputs (object set, pose grid, extractor or settings)."""


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    return x


def model_inputs(class_names: Sequence[str], space: PoseSpace, azimuths: Sequence[float] | np.ndarray,
                 elevations: Sequence[float] | np.ndarray | None, extractor_spec: dict[str, Any],
                 n_noisy: int = 0, noise_sigma: float = 0.0, max_shift: int = 0, seed: int | None = None,
                 settings: dict[str, Any] | None = None, pose_jitter: float = 0.5, pooling: float = 0.0,
                 covariance: str = "auto", regularisation: float = 1e-3,
                 common_perturbations: bool = True) -> dict[str, Any]:
    """Everything a model depends on, as a JSON-able dict (the input of ``model_checksum``).

    The statistics settings (``pose_jitter``, ``pooling``, ``covariance``, ``regularisation``,
    ``common_perturbations``) default to
    ``build_model``'s defaults; they enter the dict (and so the checksum) only when ``n_noisy > 0``.
    """
    stats = None
    if int(n_noisy) > 0:
        stats = {"pose_jitter": float(pose_jitter), "pooling": float(pooling), "covariance": covariance,
                 "regularisation": float(regularisation), "common_perturbations": bool(common_perturbations),
                 "statistics_version": STATISTICS_VERSION}
    out = _jsonable({
        "class_names": list(class_names),
        "space": {"dims": space.dims, "elevation_range": list(space.elevation_range)},
        "azimuths": [round(float(a), 9) for a in np.asarray(azimuths, dtype=np.float64)],
        "elevations": None if elevations is None else [round(float(e), 9) for e in np.asarray(elevations, float)],
        "extractor": extractor_spec,
        "n_noisy": int(n_noisy), "noise_sigma": float(noise_sigma), "max_shift": int(max_shift),
        "seed": seed, "settings": settings or {},
    })
    if stats is not None:  # models without statistics keep the checksum they always had
        out["statistics"] = _jsonable(stats)
    return out


def model_checksum(inputs: dict[str, Any]) -> str:
    """SHA-256 of the canonical JSON of ``model_inputs(...)``."""
    return hashlib.sha256(json.dumps(_jsonable(inputs), sort_keys=True).encode()).hexdigest()


@dataclass
class ObjectModel:
    """Features of the model views of every class on the pose grid.

    ``features``: (K, L_h[, L_v], *feature_shape) as the extractor's ``extract`` gives them.
    ``stat_mean``/``stat_cov``: optional Eq. 6 statistics, (K, L_h[, L_v], F) and
    (K, L_h[, L_v], F, F) (``covariance="full"``) or (K, L_h[, L_v], F) (``"diag"``), F the flattened
    feature size. ``inputs``/``checksum`` identify what it was built from.
    """

    class_names: tuple[str, ...]
    space: PoseSpace
    azimuths: np.ndarray
    elevations: np.ndarray | None
    features: np.ndarray
    extractor_config: dict[str, Any]
    extractor_arrays: dict[str, np.ndarray] = field(default_factory=dict)
    stat_mean: np.ndarray | None = None
    stat_cov: np.ndarray | None = None
    covariance: str = "none"
    inputs: dict[str, Any] = field(default_factory=dict)
    checksum: str = ""

    def __post_init__(self) -> None:
        self.class_names = tuple(self.class_names)
        self.azimuths = np.asarray(self.azimuths, dtype=np.float64)
        if self.elevations is not None:
            self.elevations = np.asarray(self.elevations, dtype=np.float64)
        self._extractor: PCAFeatures | WaveletFeatures | None = None
        self.validate()

    def validate(self) -> None:
        k = len(self.class_names)
        az = self.azimuths
        if az.ndim != 1 or az.size == 0 or np.any(np.diff(az) <= 0) or az[0] < 0 or az[-1] >= 360:
            raise ValueError("model azimuths must be a non-empty, strictly increasing list in [0, 360) degrees")
        if self.space.dims == 2:
            el = self.elevations
            if el is None or el.ndim != 1 or el.size == 0 or np.any(np.diff(el) <= 0):
                raise ValueError("a 2-D model needs a non-empty, strictly increasing elevation list")
        elif self.elevations is not None:
            raise ValueError("a 1-D model (azimuth only) takes no elevation list")
        if self.features.shape[:1 + len(self.view_shape)] != (k, *self.view_shape):
            raise ValueError(f"model features must start with shape {(k, *self.view_shape)}, got {self.features.shape}")
        if self.covariance not in ("none", "full", "diag"):
            raise ValueError(f"covariance must be 'none', 'full' or 'diag', got {self.covariance!r}")

    # -- geometry ---------------------------------------------------------------------------
    @property
    def n_classes(self) -> int:
        return len(self.class_names)

    @property
    def view_shape(self) -> tuple[int, ...]:
        if self.space.dims == 1:
            return (int(self.azimuths.size),)
        assert self.elevations is not None
        return (int(self.azimuths.size), int(self.elevations.size))

    @property
    def n_views(self) -> int:
        return int(np.prod(self.view_shape))

    @property
    def feature_shape(self) -> tuple[int, ...]:
        return tuple(self.features.shape[1 + len(self.view_shape):])

    def view_poses(self) -> np.ndarray:
        """Poses of the model views, shape (*view_shape, D)."""
        if self.space.dims == 1:
            return self.azimuths[:, None].copy()
        assert self.elevations is not None
        az, el = np.meshgrid(self.azimuths, self.elevations, indexing="ij")
        return np.stack([az, el], axis=-1)

    @property
    def extractor(self) -> PCAFeatures | WaveletFeatures:
        """The feature extractor the model was built with (rebuilt from its config and arrays)."""
        if self._extractor is None:
            self._extractor = extractor_from_config(self.extractor_config, self.extractor_arrays)
        return self._extractor

    @property
    def has_statistics(self) -> bool:
        return self.stat_mean is not None and self.stat_cov is not None

    # -- files ------------------------------------------------------------------------------
    def save(self, path: str | os.PathLike[str], overwrite: bool = False) -> Path:
        """Write the model to ``path`` (.npz). An existing file is kept (FileExistsError) unless
        ``overwrite``; the write goes to a temporary file first and replaces the target atomically."""
        p = Path(path)
        if p.suffix != ".npz":
            raise ValueError(f"model file must end in .npz, got {p}")
        if p.exists() and not overwrite:
            raise FileExistsError(f"model file {p} already exists; pass overwrite=True to replace it")
        meta = {"class_names": list(self.class_names),
                "space": {"dims": self.space.dims, "elevation_range": list(self.space.elevation_range)},
                "extractor_config": self.extractor_config, "covariance": self.covariance,
                "inputs": self.inputs, "checksum": self.checksum}
        arrays: dict[str, np.ndarray] = {
            "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
            "meta_json": np.array(json.dumps(_jsonable(meta), sort_keys=True)),
            "checksum": np.array(self.checksum),
            "azimuths": self.azimuths,
            "features": np.asarray(self.features),
        }
        if self.elevations is not None:
            arrays["elevations"] = self.elevations
        if self.stat_mean is not None and self.stat_cov is not None:
            arrays["stat_mean"] = self.stat_mean
            arrays["stat_cov"] = self.stat_cov
        for key, value in self.extractor_arrays.items():
            arrays[f"x_{key}"] = np.asarray(value)
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=p.name + ".", suffix=".tmp.npz", dir=p.parent)
        os.close(fd)
        try:
            np.savez(tmp, **arrays)  # type: ignore[arg-type]
            os.replace(tmp, p)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        return p

    @classmethod
    def load(cls, path: str | os.PathLike[str], expected_checksum: str | None = None,
             expected_inputs: dict[str, Any] | None = None) -> ObjectModel:
        """Read a model file. ``expected_checksum`` (or ``expected_inputs``, which also names the
        differing entries) guards against a model built for another object set or other settings."""
        p = Path(path)
        if not p.is_file():
            raise ModelFileError(f"model file {p} does not exist; build it first (build_model(...).save(path))")
        try:
            with np.load(p, allow_pickle=False) as data:
                files = set(data.files)
                if "format_version" not in files:
                    raise ModelFileError(f"model file {p} has no format_version entry: not an avr object model")
                version = int(data["format_version"])
                if version != FORMAT_VERSION:
                    raise ModelFileError(f"model file {p} has format_version {version}, this code reads "
                                         f"{FORMAT_VERSION}; rebuild the model")
                meta = json.loads(str(data["meta_json"]))
                arrays = {k: np.array(data[k]) for k in files}
        except ModelFileError:
            raise
        except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError, json.JSONDecodeError) as exc:
            raise ModelFileError(f"model file {p} is unreadable or corrupt ({type(exc).__name__}: {exc}); "
                                 "delete it and rebuild the model") from exc
        checksum = str(meta.get("checksum", ""))
        if expected_inputs is not None:
            stored = meta.get("inputs", {})
            exp = _jsonable(expected_inputs)
            diff = sorted(k for k in set(stored) | set(exp) if stored.get(k) != exp.get(k))
            if diff:
                detail = "; ".join(f"{k}: file has {_short(stored.get(k))}, expected {_short(exp.get(k))}" for k in diff)
                raise ModelMismatchError(f"model file {p} was built for other inputs ({detail}); rebuild it")
            expected_checksum = expected_checksum or model_checksum(exp)
        if expected_checksum is not None and checksum != expected_checksum:
            names = meta.get("class_names")
            raise ModelMismatchError(
                f"model file {p} has checksum {checksum[:12]}... (classes {names}, extractor "
                f"{meta.get('extractor_config', {}).get('type')}), expected {expected_checksum[:12]}...: it was built "
                "for another object set or other settings; rebuild it")
        stored_inputs = meta.get("inputs", {})
        if "stat_mean" in arrays and isinstance(stored_inputs, dict):
            version = (stored_inputs.get("statistics") or {}).get("statistics_version", 1)
            if version != STATISTICS_VERSION:
                log.warning("model file %s has view statistics of version %s, this code estimates version %d "
                            "(common perturbations, pose jitter): its Gaussian likelihood is overconfident on "
                            "off-grid views; delete the file and rebuild the model", p, version, STATISTICS_VERSION)
        try:
            sp = meta["space"]
            space = PoseSpace(int(sp["dims"]), tuple(sp["elevation_range"]))
            xarr = {k[2:]: v for k, v in arrays.items() if k.startswith("x_")}
            return cls(class_names=tuple(meta["class_names"]), space=space, azimuths=arrays["azimuths"],
                       elevations=arrays.get("elevations"), features=arrays["features"],
                       extractor_config=meta["extractor_config"], extractor_arrays=xarr,
                       stat_mean=arrays.get("stat_mean"), stat_cov=arrays.get("stat_cov"),
                       covariance=meta.get("covariance", "none"), inputs=meta.get("inputs", {}), checksum=checksum)
        except (KeyError, ValueError, TypeError) as exc:
            raise ModelFileError(f"model file {p} is inconsistent ({exc}); delete it and rebuild the model") from exc


def _short(x: Any) -> str:
    s = json.dumps(x)
    return s if len(s) <= 80 else s[:77] + "..."


def build_inputs(class_names: Sequence[str], space: PoseSpace, azimuths: Sequence[float] | np.ndarray,
                 elevations: Sequence[float] | np.ndarray | None, extractor: PCAFeatures | WaveletFeatures,
                 n_components: int = 10, n_noisy: int = 0, noise_sigma: float = 0.02, max_shift: int = 1,
                 seed: int | None = None, settings: dict[str, Any] | None = None, **statistics: Any) -> dict[str, Any]:
    """The inputs (``model_inputs``) that ``build_model`` with these arguments records, without building:
    compare them with a model file's before using it (``ObjectModel.load(path, expected_inputs=...)``)."""
    return model_inputs(class_names, space, azimuths, elevations, _spec(extractor, n_components), n_noisy,
                        noise_sigma, max_shift, seed, settings, **statistics)


def _spec(extractor: PCAFeatures | WaveletFeatures, n_components: int) -> dict[str, Any]:
    if isinstance(extractor, PCAFeatures):
        return {"type": "pca", "n_components": int(n_components if not extractor.fitted else extractor.n_components)}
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
                extractor: str | PCAFeatures | WaveletFeatures = "pca", n_components: int = 10,
                n_noisy: int = 0, noise_sigma: float = 0.02, max_shift: int = 1,
                rng: np.random.Generator | int | None = None, covariance: str = "auto",
                regularisation: float = 1e-3, settings: dict[str, Any] | None = None,
                progress: bool = True, pose_jitter: float = 0.5, pooling: float = 0.0,
                common_perturbations: bool = True) -> ObjectModel:
    """Render every model view, extract its features and (``n_noisy > 0``) the Eq. 6 statistics.

    ``render(class_name, pose) -> image`` (uint8). ``extractor``: "pca" (an eigenspace with
    ``n_components`` is fitted to all model images), "wavelet", or an extractor instance (an unfitted
    ``PCAFeatures`` is fitted here). Statistics: ``n_noisy`` copies of each model image, each shifted by
    up to ``max_shift`` pixels (uniform integers) and with Gaussian noise of ``noise_sigma`` (intensity,
    images in [0, 1]); covariance ``"full"``, ``"diag"`` or ``"auto"`` (full up to 64 feature dims),
    regularised by adding ``regularisation`` x (mean variance) + 1e-9 to the diagonal. ``settings`` (render
    or scenario settings, JSON-able) enter the checksum.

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
    covariance estimates (the main cause of the wrong-certain cups episodes). These settings enter the
    model's inputs and checksum; ``pose_jitter=0, pooling=0, common_perturbations=False`` is the earlier
    estimate.
    """
    if not (np.isfinite(pose_jitter) and 0.0 <= pose_jitter <= 1.0):
        raise ValueError(f"pose_jitter must be in [0, 1] grid steps (0 = off, 0.5 = half a step), got {pose_jitter}")
    if not (np.isfinite(pooling) and 0.0 <= pooling <= 1.0):
        raise ValueError(f"pooling must be in [0, 1] (0 = per-view covariance, 1 = one pooled covariance), "
                         f"got {pooling}")
    names = tuple(class_names)
    if not names:
        raise ValueError("class_names must name at least one class")
    seed = rng if isinstance(rng, int) else None
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    if isinstance(extractor, str):
        if extractor == "pca":
            ext: PCAFeatures | WaveletFeatures = PCAFeatures()
        elif extractor == "wavelet":
            ext = WaveletFeatures()
        else:
            raise ValueError(f"extractor must be 'pca', 'wavelet' or an extractor instance, got {extractor!r}")
    else:
        ext = extractor
    if int(n_noisy) < 0 or (0 < int(n_noisy) < 2):
        raise ValueError(f"n_noisy must be 0 (no statistics) or >= 2 copies per view, got {n_noisy}")
    if covariance not in ("auto", "full", "diag"):
        raise ValueError(f"covariance must be 'auto', 'full' or 'diag', got {covariance!r}")
    az = np.asarray(azimuths, dtype=np.float64)
    el = None if elevations is None else np.asarray(elevations, dtype=np.float64)
    if space.dims == 1:
        poses = az[:, None]
    else:
        if el is None:
            raise ValueError("a 2-D pose space needs the model's elevation list")
        a2, e2 = np.meshgrid(az, el, indexing="ij")
        poses = np.column_stack([a2.ravel(), e2.ravel()])
    inputs = build_inputs(names, space, az, el, ext, n_components, n_noisy, noise_sigma, max_shift, seed,
                          settings, pose_jitter=pose_jitter, pooling=pooling, covariance=covariance,
                          regularisation=regularisation, common_perturbations=common_perturbations)
    view_shape = (az.size,) if space.dims == 1 else (az.size, el.size)  # type: ignore[union-attr]
    greys = []
    for name in tqdm(names, desc="model views", disable=not progress, unit="class"):
        greys.append(np.stack([to_grey(render(name, p)) for p in poses]))
    grey = np.stack(greys)  # (K, L, H, W)
    k, n_views = grey.shape[:2]
    if isinstance(ext, PCAFeatures) and not ext.fitted:
        ext.fit(grey.reshape(k * n_views, *grey.shape[2:]), n_components)
    feats = ext.extract_many(grey.reshape(k * n_views, *grey.shape[2:]))
    fshape = feats.shape[1:]
    features = feats.reshape(k, *view_shape, *fshape)
    stat_mean = stat_cov = None
    cov_kind = "none"
    if n_noisy:
        f_dim = int(np.prod(fshape))
        cov_kind = covariance if covariance != "auto" else ("full" if f_dim <= _FULL_COVARIANCE_MAX_DIM else "diag")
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

        if common_perturbations:
            for u_view in tqdm(range(n_views), desc="view statistics", disable=not progress, unit="view"):
                per_class = _perturbed_copies(grey, u_view, int(n_noisy), noise_sigma, max_shift, float(pose_jitter),
                                              nb, gen)
                feats_all = ext.extract_many(per_class.reshape(k * int(n_noisy), *per_class.shape[2:]))
                feats_all = feats_all.reshape(k, int(n_noisy), -1)
                for c in range(k):
                    add(c * n_views + u_view, feats=feats_all[c])
        else:  # independent perturbations per class and view (the estimate of statistics_version 1)
            for v in tqdm(range(k * n_views), desc="view statistics", disable=not progress, unit="view"):
                if pose_jitter > 0:
                    u = gen.random((int(n_noisy), 2))
                    base = _pose_jittered(grey[v // n_views], v % n_views, float(pose_jitter), nb, u)
                    add(v, _shift_and_noise(base, noise_sigma, max_shift, gen))
                else:
                    add(v, _noisy_copies(flat[v], int(n_noisy), noise_sigma, max_shift, gen))
        if pooling > 0:
            covs = (1.0 - pooling) * covs + pooling * covs.mean(axis=0)
        var = np.diagonal(covs, axis1=1, axis2=2) if cov_kind == "full" else covs
        ridge = regularisation * var.mean(axis=1) + 1e-9  # per view, as before
        if cov_kind == "full":
            covs[:, np.arange(f_dim), np.arange(f_dim)] += ridge[:, None]
        else:
            covs = covs + ridge[:, None]
        stat_mean = means.reshape(k, *view_shape, f_dim)
        stat_cov = covs.reshape(k, *view_shape, *covs.shape[1:])
    return ObjectModel(class_names=names, space=space, azimuths=az, elevations=el, features=features,
                       extractor_config=ext.config(), extractor_arrays=ext.to_arrays(), stat_mean=stat_mean,
                       stat_cov=stat_cov, covariance=cov_kind, inputs=inputs, checksum=model_checksum(inputs))
