"""The regular pose grid: cells over the pose space for gridded densities (entropy reward, fast EKL).

One class, two cell layouts in azimuth (both tile the circle with ``n_az = 360 / azimuth_step`` cells):

- ``centred=True`` (the density / entropy grid, ``density.grid_density``): cell ``i`` is centred on
  ``i step`` (it covers ``[i step - step/2, i step + step/2)`` modulo 360); poses are brought into the
  space first (``PoseSpace.wrap``: azimuth modulo 360, elevation reflected into the band).
- ``centred=False`` (the fast EKL's grid, ``ekl.FastEKL``): cell ``i`` covers ``[i step, (i + 1) step)``, so
  an integer grid shift is a shift by whole cells; the azimuth is taken modulo 360 and the elevation cell
  clipped to the band.

Elevation (2-D): ``n_el`` cells tiling the band exactly, centred on ``lo + (j + 1/2) step``. The steps must
divide 360 and the band width (within 1e-6). ``elevation_step=None``: about the azimuth step, adjusted to
divide the band. Nothing here imports rclpy.
"""
from __future__ import annotations

import numpy as np

from .angles import AZIMUTH, ELEVATION, wrap_azimuth
from .types import PoseSpace

__all__ = ["PoseGrid"]


class PoseGrid:
    """A regular grid of cells over the pose space (see the module docstring); ``shape`` is ``(n_az,)`` or
    ``(n_az, n_el)``."""

    def __init__(self, space: PoseSpace, azimuth_step: float = 1.0, elevation_step: float | None = None,
                 centred: bool = True) -> None:
        self.space = space
        self.centred = bool(centred)
        self.azimuth_step = float(azimuth_step)
        if not (np.isfinite(self.azimuth_step) and 0 < self.azimuth_step <= 360.0):
            raise ValueError(f"azimuth_step (az_step) must be in (0, 360] degrees, got {azimuth_step}")
        n_az = 360.0 / self.azimuth_step
        if abs(n_az - round(n_az)) > 1e-6:
            raise ValueError(f"azimuth_step (az_step) must divide 360 degrees evenly, got {azimuth_step}")
        self.n_az = int(round(n_az))
        self.azimuths = np.arange(self.n_az, dtype=np.float64) * self.azimuth_step
        if space.dims == 2:
            lo, hi = space.elevation_range
            width = hi - lo
            step = self.azimuth_step if elevation_step is None else float(elevation_step)
            if elevation_step is None:
                step = width / max(1, int(round(width / step)))
            if not (np.isfinite(step) and 0 < step <= width):
                raise ValueError(f"elevation_step (el_step) must be in (0, {width}] degrees, got {elevation_step}")
            n_el = width / step
            if abs(n_el - round(n_el)) > 1e-6:
                raise ValueError(f"elevation_step (el_step) must divide the elevation band width {width} degrees, "
                                 f"got {step}")
            self.elevation_step = float(step)
            self.n_el = int(round(n_el))
            self.elevations = lo + (np.arange(self.n_el, dtype=np.float64) + 0.5) * self.elevation_step
        else:
            self.elevation_step = 0.0
            self.n_el = 0
            self.elevations = np.zeros(0)

    @property
    def dims(self) -> int:
        return self.space.dims

    @property
    def shape(self) -> tuple[int, ...]:
        return (self.n_az,) if self.space.dims == 1 else (self.n_az, self.n_el)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    @property
    def steps(self) -> np.ndarray:
        """Cell size per axis in degrees, shape (D,)."""
        return np.array([self.azimuth_step] if self.space.dims == 1 else [self.azimuth_step, self.elevation_step])

    @property
    def cell_volume(self) -> float:
        """Cell size in degrees^D."""
        return float(np.prod(self.steps))

    def centres(self) -> np.ndarray:
        """Cell centres, shape (*shape, D), in C order of ``shape`` (azimuth: of the centred layout)."""
        if self.space.dims == 1:
            return self.azimuths[:, None].copy()
        az, el = np.meshgrid(self.azimuths, self.elevations, indexing="ij")
        return np.stack([az, el], axis=-1)

    def cell_index(self, poses: np.ndarray) -> tuple[np.ndarray, ...]:
        """The cell of each pose (n, D) per axis: ``(azimuth index,)`` or ``(azimuth index, elevation index)``."""
        if self.centred:
            p = self.space.wrap(np.asarray(poses, dtype=np.float64).reshape(-1, self.space.dims))
            ia = np.floor(p[:, AZIMUTH] / self.azimuth_step + 0.5).astype(np.int64) % self.n_az
        else:
            p = np.asarray(poses, dtype=np.float64).reshape(-1, self.space.dims)
            ia = np.floor(wrap_azimuth(p[:, AZIMUTH]) / self.azimuth_step).astype(np.int64) % self.n_az
        if self.space.dims == 1:
            return (ia,)
        lo, _ = self.space.elevation_range
        ie = np.clip(np.floor((p[:, ELEVATION] - lo) / self.elevation_step).astype(np.int64), 0, self.n_el - 1)
        return ia, ie

    def index(self, poses: np.ndarray) -> np.ndarray:
        """Flat cell index (C order of ``shape``) of each pose (n, D)."""
        idx = self.cell_index(poses)
        if self.space.dims == 1:
            return idx[0]
        return idx[0] * self.n_el + idx[1]

    def __repr__(self) -> str:
        return f"PoseGrid(shape={self.shape}, steps={self.steps.tolist()}, centred={self.centred})"
