"""The object model (paper 2.2, 3.3): per class, the features of L model views on a pose grid; its file format.

1-D: L = L_h views on the azimuth circle; 2-D: L = L_h x L_v views on an azimuth x elevation grid.
For the Gaussian likelihood (Eq. 6) every view also carries the mean and (regularised) covariance of
the features of n noisy, shifted copies of its image. How a model is built (rendering, features, the
Eq. 6 statistics) is ``core.model_build``.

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
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .features import PCAFeatures, WaveletFeatures, extractor_from_config
from .files import remove_leftovers, write_npz
from .types import PoseSpace

__all__ = ["FORMAT_VERSION", "STATISTICS_VERSION", "ModelError", "ModelFileError", "ModelMismatchError",
           "ObjectModel", "model_checksum", "model_inputs"]

log = logging.getLogger(__name__)

FORMAT_VERSION = 1
# Version of how the Eq. 6 view statistics are estimated (in the checksum: a model built by older code
# is rebuilt, not silently used). 2: copies also pose-jittered, the same perturbations for every class at a
# view, per-view covariance shrunk towards the pooled one.
STATISTICS_VERSION = 2
#: how far an eigenspace read from a file may be from orthonormal (largest entry of Phi Phi^T - I); a fit is
#: orthonormal to about 1e-12
ORTHONORMAL_TOLERANCE = 1e-6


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
    ``common_perturbations``) default to ``core.model_build.ModelBuildSettings``' defaults; they enter the
    dict (and so the checksum) only when ``n_noisy > 0``.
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
        return write_npz(p, arrays, what="object model")  # atomic; a full disk: FileWriteError, no .tmp.npz left

    @classmethod
    def load(cls, path: str | os.PathLike[str], expected_checksum: str | None = None,
             expected_inputs: dict[str, Any] | None = None) -> ObjectModel:
        """Read a model file. ``expected_checksum`` (or ``expected_inputs``, which also names the
        differing entries) guards against a model built for another object set or other settings. Temporary files
        that a writer killed while saving left in the model's directory are removed first
        (``core.files.remove_leftovers``)."""
        p = Path(path)
        remove_leftovers(p.parent)
        if not p.is_file():
            raise ModelFileError(f"model file {p} does not exist; build it first (core.model_build.build_model(...).save(path))")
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
            model = cls(class_names=tuple(meta["class_names"]), space=space, azimuths=arrays["azimuths"],
                        elevations=arrays.get("elevations"), features=arrays["features"],
                        extractor_config=meta["extractor_config"], extractor_arrays=xarr,
                        stat_mean=arrays.get("stat_mean"), stat_cov=arrays.get("stat_cov"),
                        covariance=meta.get("covariance", "none"), inputs=meta.get("inputs", {}), checksum=checksum)
        except (KeyError, ValueError, TypeError) as exc:
            raise ModelFileError(f"model file {p} is inconsistent ({exc}); delete it and rebuild the model") from exc
        problem = content_problem(model)
        if problem is not None:
            raise ModelFileError(f"model file {p}: {problem}; the file is damaged or was edited: delete it and "
                                 "rebuild the model")
        return model


def _short(x: Any) -> str:
    s = json.dumps(x)
    return s if len(s) <= 80 else s[:77] + "..."


def _first_bad(values: np.ndarray) -> str:
    """Where the first non-finite entry of ``values`` is and what it holds."""
    idx = np.argwhere(~np.isfinite(values))[0]
    return f"{values[tuple(idx)]} at index {tuple(int(i) for i in idx)}"


def extractor_problem(model: ObjectModel, tolerance: float = ORTHONORMAL_TOLERANCE) -> str | None:
    """What is wrong with the feature extractor's arrays (the file's ``x_*``), naming the array; None: nothing.

    Every array numeric and finite; for the eigenspace (Eq. 1) the mean of the image shape the config records,
    ``n_components`` rows of that many pixels, orthonormal within ``tolerance`` (the largest entry of
    ``Phi Phi^T - I``), non-negative eigenvalues, one per row, and feature vectors of ``n_components`` values.
    """
    for key, a in model.extractor_arrays.items():
        a = np.asarray(a)
        if not np.issubdtype(a.dtype, np.number) or a.size == 0:
            return f"array 'x_{key}' must be a non-empty numeric array, got dtype {a.dtype} of shape {a.shape}"
        if not np.all(np.isfinite(a)):
            return f"array 'x_{key}' holds a non-finite value ({_first_bad(a)})"
    if model.extractor_config.get("type") != "pca":
        return None
    missing = [k for k in ("pca_mean", "pca_components", "pca_eigenvalues") if k not in model.extractor_arrays]
    if missing:
        return f"array 'x_{missing[0]}' is missing (the eigenspace needs x_pca_mean, x_pca_components, x_pca_eigenvalues)"
    mean, comps, evals = (np.asarray(model.extractor_arrays[k], dtype=np.float64)
                          for k in ("pca_mean", "pca_components", "pca_eigenvalues"))
    shape = model.extractor_config.get("image_shape")
    nc = model.extractor_config.get("n_components")
    if mean.ndim != 2 or (shape is not None and list(mean.shape) != list(shape)):
        return f"array 'x_pca_mean' has shape {mean.shape}, the model's config records images of {shape}"
    n = int(comps.shape[0]) if comps.ndim else 0
    if comps.shape != (nc, mean.size):
        return (f"array 'x_pca_components' has shape {comps.shape}, expected ({nc}, {mean.size}) ({nc} components "
                f"of {mean.shape[0]}x{mean.shape[1]} images)")
    if evals.shape != (n,):
        return f"array 'x_pca_eigenvalues' has shape {evals.shape}, expected ({n},): one per component"
    if np.any(evals < 0):
        return f"array 'x_pca_eigenvalues' holds a negative variance ({float(evals.min()):.3g})"
    deviation = float(np.abs(comps @ comps.T - np.eye(n)).max())
    if deviation > tolerance:
        return (f"array 'x_pca_components' is not orthonormal: its rows' products deviate from the identity by up to "
                f"{deviation:.3g} (tolerance {tolerance:g})")
    if model.feature_shape != (n,):
        return f"array 'features' holds vectors of shape {model.feature_shape}, the eigenspace has {n} components"
    return None


def content_problem(model: ObjectModel) -> str | None:
    """What is wrong with a loaded model's numbers (None: nothing), naming the array.

    Checked: the arrays' shapes against the recorded inputs (classes, pose grid) and each other, finite
    features and Eq. 6 statistics, the feature extractor's arrays (:func:`extractor_problem`), positive (definite)
    covariances, and no class whose features or statistics are another class's (a copied class decides at chance
    level between the two).
    """
    stored = model.inputs if isinstance(model.inputs, dict) else {}
    names = stored.get("class_names")
    if names is not None and list(names) != list(model.class_names):
        return f"array 'meta_json' class_names {list(model.class_names)} differ from the recorded inputs {names}"
    az = stored.get("azimuths")
    if az is not None and len(az) != model.azimuths.size:
        return f"array 'azimuths' has {model.azimuths.size} views, the recorded settings have {len(az)}"
    el = stored.get("elevations")
    if el is not None and (model.elevations is None or len(el) != model.elevations.size):
        got = None if model.elevations is None else model.elevations.size
        return f"array 'elevations' has {got} views, the recorded settings have {len(el)}"
    if not np.issubdtype(model.features.dtype, np.number) or model.features.size == 0:
        return f"array 'features' must be a non-empty numeric array, got dtype {model.features.dtype}"
    if not np.all(np.isfinite(model.features)):
        return f"array 'features' holds a non-finite value ({_first_bad(model.features)})"
    problem = extractor_problem(model)
    if problem is not None:
        return problem
    k, views = model.n_classes, model.view_shape
    f = int(np.prod(model.feature_shape))
    stats = {"stat_mean": model.stat_mean, "stat_cov": model.stat_cov}
    if (model.stat_mean is None) != (model.stat_cov is None):
        return "arrays 'stat_mean' and 'stat_cov' must both be present or both absent"
    if model.stat_mean is not None and model.stat_cov is not None:
        if model.covariance == "none":
            return "arrays 'stat_mean'/'stat_cov' are present but the model's covariance is 'none'"
        want = {"stat_mean": (k, *views, f),
                "stat_cov": (k, *views, f, f) if model.covariance == "full" else (k, *views, f)}
        for key, shape in want.items():
            a = stats[key]
            assert a is not None
            if a.shape != shape:
                return f"array '{key}' has shape {a.shape}, expected {shape} ({k} classes, views {views}, {f} features)"
            if not np.all(np.isfinite(a)):
                return f"array '{key}' holds a non-finite value ({_first_bad(a)})"
        cov = model.stat_cov.reshape(-1, f, f) if model.covariance == "full" else model.stat_cov.reshape(-1, f)
        if model.covariance == "full":
            if not np.allclose(cov, np.swapaxes(cov, 1, 2), rtol=1e-6, atol=1e-12):
                return "array 'stat_cov' holds a covariance that is not symmetric"
            smallest = np.linalg.eigvalsh(cov)[:, 0]
            if np.any(smallest <= 0):
                v = int(np.argmin(smallest))
                return (f"array 'stat_cov' holds a covariance that is not positive definite (view {v}: smallest "
                        f"eigenvalue {float(smallest[v]):.3g})")
        elif np.any(cov <= 0):
            return f"array 'stat_cov' holds a non-positive variance ({float(cov.min()):.3g})"
    elif model.covariance != "none":
        return f"the model's covariance is {model.covariance!r} but it has no 'stat_mean'/'stat_cov' arrays"
    for key, a in {"features": model.features, **stats}.items():
        if a is None or k < 2:
            continue
        flat = a.reshape(k, -1)
        for i in range(k):
            for j in range(i + 1, k):
                if np.array_equal(flat[i], flat[j]):
                    return (f"array '{key}' of class {model.class_names[j]!r} is identical to class "
                            f"{model.class_names[i]!r}'s (copied statistics)")
    return None
