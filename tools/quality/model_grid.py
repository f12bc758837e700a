"""The 2-D model-view grid of the quality scripts (figures, objects10): azimuths 0..360 in ``az_step``,
elevations over the pose space's band in ``el_step``, and every (azimuth, elevation) pair."""
from __future__ import annotations

import numpy as np

from avr_nodes.core.types import PoseSpace


def model_grid(space: PoseSpace, az_step: float, el_step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(azimuths, elevations, poses)``; ``poses`` (n_az * n_el, 2), azimuth-major (as ``build_model``'s grid)."""
    lo, hi = space.elevation_range
    az = np.arange(0.0, 360.0, az_step)
    el = np.arange(lo, hi + 1e-9, el_step)
    a2, e2 = np.meshgrid(az, el, indexing="ij")
    return az, el, np.column_stack([a2.ravel(), e2.ravel()])
