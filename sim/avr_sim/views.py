"""Model views: the object alone (on the table top, no arm) from a virtual camera. ROS-free.

``ModelViewRenderer(object_set).render("A1", [azimuth])`` returns one uint8 image; ``render_grid`` renders
many poses and caches them on disk (``.npz``, ``allow_pickle=False``) keyed by the object set, the class,
the poses and every render setting. Poses are ``[azimuth]`` (at ``fixed_elevation``) or
``[azimuth, elevation]`` in degrees, continuous (off-grid poses are rendered exactly).

One pybullet client (``p.DIRECT``, ``p.ER_TINY_RENDERER``) per renderer; ``close()`` (or ``with``)
disconnects it.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import zlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pybullet as p

from avr_nodes.core.scenario import Scenario

from . import assets
from .client import PybulletClientOwner
from .objects import ObjectSet
from .objects import object_set as _object_set
from .stage import SHIFT_REFERENCE_PX, Stage, check_render_settings, finish_image

log = logging.getLogger(__name__)

FORMAT_VERSION = 1
RENDER_VERSION = 1  # bump when the scene or renderer changes what an image looks like (invalidates caches)


def check_elevation_range(elevation_range: Sequence[float]) -> tuple[float, float]:
    lo, hi = (float(x) for x in elevation_range)
    if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 <= lo < hi <= 89.0):
        raise ValueError(f"elevation_range must satisfy 0 <= lo < hi <= 89 degrees, got {tuple(elevation_range)}")
    return lo, hi


def pose_to_az_el(pose: np.ndarray | Sequence[float], fixed_elevation: float,
                  elevation_range: tuple[float, float]) -> tuple[float, float]:
    """Validate a pose ``[azimuth]`` or ``[azimuth, elevation]`` (degrees) and return (azimuth, elevation)."""
    arr = np.asarray(pose, dtype=np.float64)
    if arr.ndim > 1 or arr.size not in (1, 2):
        raise ValueError(f"pose must be [azimuth] or [azimuth, elevation] in degrees, got shape {arr.shape}")
    arr = arr.reshape(-1)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"pose must be finite, got {arr.tolist()}")
    az = float(np.mod(arr[0], 360.0))
    el = float(arr[1]) if arr.size == 2 else float(fixed_elevation)
    lo, hi = elevation_range
    if not lo - 1e-9 <= el <= hi + 1e-9:
        raise ValueError(f"elevation {el:.3f} deg is outside the allowed band [{lo}, {hi}] deg")
    return az, el


class ModelViewRenderer(PybulletClientOwner):
    """Render the object alone from a virtual camera on the viewing hemisphere.

    Parameters: ``object_set`` (name or ObjectSet), ``width``/``height`` (pixels), ``fov_deg`` (vertical
    field of view), ``radius`` (m, camera distance from the hemisphere centre; default the set's),
    ``background`` (uniform|mild|heavy), ``image_noise_sigma`` (grey levels), ``encoding`` (mono8|rgb8),
    ``cache_dir``, ``fixed_elevation`` (degrees, for 1-D poses), ``elevation_range`` (the allowed band),
    ``object_shift_px`` (maximum random object shift per axis in pixels at 256x256, scaled with the
    width; 0 = centred), ``seed`` (noise and shifts), ``background_seed`` (clutter layout).
    """

    def __init__(self, object_set: str | ObjectSet, width: int = Scenario.image_width,
                 height: int = Scenario.image_height, fov_deg: float = Scenario.fov_deg,
                 radius: float | None = None, background: str = "uniform", image_noise_sigma: float = 0.0,
                 encoding: str = "mono8", cache_dir: str | os.PathLike[str] | None = None,
                 fixed_elevation: float = Scenario.fixed_elevation_deg, elevation_range: Sequence[float] = (10.0, 80.0),
                 object_shift_px: float = 0.0, seed: int = 0, background_seed: int = 0) -> None:
        self.object_set = _object_set(object_set) if isinstance(object_set, str) else object_set
        check_render_settings(width, height, fov_deg, encoding, image_noise_sigma, background)
        self.width, self.height, self.fov_deg = int(width), int(height), float(fov_deg)
        self.radius = float(self.object_set.default_radius if radius is None else radius)
        if not (np.isfinite(self.radius) and 0.15 <= self.radius <= 1.2):
            raise ValueError(f"radius must lie in [0.15, 1.2] m, got {radius}")
        self.elevation_range = check_elevation_range(elevation_range)
        self.fixed_elevation = float(fixed_elevation)
        lo, hi = self.elevation_range
        if not (np.isfinite(self.fixed_elevation) and lo <= self.fixed_elevation <= hi):
            raise ValueError(f"fixed_elevation must lie in the band [{lo}, {hi}] deg, got {fixed_elevation}")
        if not (np.isfinite(object_shift_px) and 0.0 <= object_shift_px <= 64.0):
            raise ValueError(f"object_shift_px must lie in [0, 64] (pixels at 256x256), got {object_shift_px}")
        self.background = background
        self.image_noise_sigma = float(image_noise_sigma)
        self.encoding = encoding
        self.object_shift_px = float(object_shift_px)
        self.seed = int(seed)
        self.background_seed = int(background_seed)
        self.cache_dir = assets.resolve_cache_dir(cache_dir)
        self._rng = np.random.default_rng(self.seed)
        self.client = p.connect(p.DIRECT)
        if self.client < 0:
            raise RuntimeError("pybullet could not start a DIRECT client")
        try:
            self.stage = Stage(self.client, self.object_set, background, self.background_seed, self.cache_dir)
        except BaseException:
            p.disconnect(self.client)
            raise

    # ------------------------------------------------------------------ lifecycle
    @property
    def class_names(self) -> tuple[str, ...]:
        return self.object_set.class_names

    def _check_open(self) -> None:
        if self.client is None or self.client < 0 or not p.isConnected(self.client):
            raise RuntimeError("ModelViewRenderer is closed (its pybullet client is disconnected); make a new one")

    # ------------------------------------------------------------------ rendering
    @property
    def rng(self) -> np.random.Generator:
        """The Generator of ``render``'s noise and shifts (seeded by ``seed``); assign one to reseed, e.g. per
        episode: the same Generator state gives the same bytes."""
        return self._rng

    @rng.setter
    def rng(self, value: np.random.Generator) -> None:
        if not isinstance(value, np.random.Generator):
            raise TypeError(f"ModelViewRenderer.rng must be a numpy.random.Generator, got {type(value).__name__}")
        self._rng = value

    @property
    def max_shift(self) -> float:
        return self.object_shift_px * self.width / SHIFT_REFERENCE_PX

    def _render(self, class_name: str, pose: np.ndarray | Sequence[float], rng: np.random.Generator) -> np.ndarray:
        az, el = pose_to_az_el(pose, self.fixed_elevation, self.elevation_range)
        if self.stage.current != class_name:
            self.stage.set_object(class_name)
        self.stage.set_yaw(0.0)
        eye = self.stage.world_viewpoint(az, el, self.radius)
        shift = (0.0, 0.0)
        if self.max_shift > 0.0:
            sx, sy = rng.uniform(-self.max_shift, self.max_shift, 2)
            shift = (float(sx), float(sy))
        rgb, _ = self.stage.render_rgb(eye, self.stage.centre, (0.0, 0.0, 1.0), self.width, self.height,
                                       self.fov_deg, shift_px=shift)
        return finish_image(rgb, self.encoding, self.image_noise_sigma, rng)

    def render(self, class_name: str, pose: np.ndarray | Sequence[float]) -> np.ndarray:
        """One image (H, W) mono8 or (H, W, 3) rgb8 of ``class_name`` seen from ``pose`` (degrees).

        Noise and shifts come from the renderer's own Generator (seeded by ``seed``): the same sequence of
        calls gives the same bytes.
        """
        self._check_open()
        self.object_set.check_class(class_name)
        return self._render(class_name, pose, self._rng)

    def settings(self) -> dict:
        """Every setting that changes an image (the cache key, with the object set and the grid)."""
        return {
            "render_version": RENDER_VERSION, "asset_version": assets.ASSET_VERSION, "object_set": self.object_set.name,
            "width": self.width, "height": self.height, "fov_deg": self.fov_deg, "radius": self.radius,
            "background": self.background, "background_seed": self.background_seed,
            "image_noise_sigma": self.image_noise_sigma, "encoding": self.encoding,
            "fixed_elevation": self.fixed_elevation, "elevation_range": list(self.elevation_range),
            "object_shift_px": self.object_shift_px, "seed": self.seed, "pybullet_api": p.getAPIVersion(),
            # an object set's own geometry version, only when set (> 0): the other sets' keys stay as they were
            **({"geometry_version": self.object_set.geometry_version} if self.object_set.geometry_version else {}),
            # a set from a user's file: the hash of its settings and mesh / texture bytes (built-in sets: none)
            **({"object_set_content": self.object_set.content_key} if self.object_set.content_key else {}),
        }

    def cache_path(self, class_name: str, poses: np.ndarray) -> tuple[Path, str]:
        poses = np.ascontiguousarray(poses, dtype=np.float64)
        h = hashlib.sha256(json.dumps(self.settings(), sort_keys=True).encode())
        h.update(class_name.encode())
        h.update(str(poses.shape).encode())
        h.update(poses.tobytes())
        key = h.hexdigest()
        folder = self.cache_dir / "model_views"
        return folder / f"{self.object_set.name}_{class_name}_{key[:20]}.npz", key

    def render_grid(self, class_name: str, poses: np.ndarray | Sequence[Sequence[float]], use_cache: bool = True,
                    progress: bool = False) -> np.ndarray:
        """Images (N, H, W[, 3]) uint8 of ``class_name`` at each of ``poses`` (N, 1|2), cached on disk.

        Noise and shifts of a grid come from a Generator seeded by (seed, class, poses), so a grid's
        images do not depend on what was rendered before.
        """
        self._check_open()
        self.object_set.check_class(class_name)
        arr = np.asarray(poses, dtype=np.float64)
        if arr.ndim == 1:
            arr = arr[:, None]
        if arr.ndim != 2 or arr.shape[1] not in (1, 2) or arr.shape[0] == 0:
            raise ValueError(f"poses must have shape (N, 1) or (N, 2) with N >= 1, got {np.shape(poses)}")
        for row in arr:
            pose_to_az_el(row, self.fixed_elevation, self.elevation_range)
        path, key = self.cache_path(class_name, arr)
        if use_cache and path.exists():
            try:
                with np.load(path, allow_pickle=False) as data:
                    if int(data["format_version"]) == FORMAT_VERSION and str(data["key"]) == key:
                        return data["images"]
                log.warning("model-view cache %s does not match its key; re-rendering", path)
            except (OSError, ValueError, KeyError) as exc:
                log.warning("model-view cache %s is unreadable (%s); re-rendering", path, exc)
        rng = np.random.default_rng([self.seed, self.object_set.class_names.index(class_name)
                                     if class_name in self.object_set.class_names else 999,
                                     zlib.crc32(arr.tobytes())])
        rows = arr
        if progress:
            from tqdm import tqdm

            rows = tqdm(arr, desc=f"model views {self.object_set.name}/{class_name}", unit="view")
        images = np.stack([self._render(class_name, row, rng) for row in rows])
        if use_cache:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
            np.savez_compressed(tmp, format_version=np.int64(FORMAT_VERSION), key=np.str_(key), images=images,
                                poses=arr, settings=np.str_(json.dumps(self.settings(), sort_keys=True)),
                                class_name=np.str_(class_name))
            os.replace(tmp, path)
        return images
