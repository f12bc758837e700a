"""The pose space the simulator works in. ROS-free.

``avr_sim`` sits below ``avr_nodes`` (``avr_nodes -> avr_sim -> avr_interfaces``) and so cannot import
``avr_nodes.core.types.PoseSpace``; ``SimPoseSpace`` has the same fields and the same semantics (azimuth
modulo 360, elevation reflected into its band) for the parts the simulator needs. ``Simulator(space=...)``
accepts the core's ``PoseSpace`` (any object with ``dims``, ``elevation_range``, ``wrap``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SimPoseSpace:
    dims: int = 1
    elevation_range: tuple[float, float] = (10.0, 80.0)

    def __post_init__(self) -> None:
        if self.dims not in (1, 2):
            raise ValueError(f"dims must be 1 (azimuth) or 2 (azimuth, elevation), got {self.dims}")
        lo, hi = self.elevation_range
        if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 <= lo < hi <= 89.0):
            raise ValueError(f"elevation_range must satisfy 0 <= lo < hi <= 89 degrees, got {self.elevation_range}")

    @property
    def axis_names(self) -> tuple[str, ...]:
        return ("azimuth", "elevation")[: self.dims]

    def wrap(self, poses: np.ndarray) -> np.ndarray:
        out = np.array(poses, dtype=np.float64, copy=True)
        out[..., 0] = np.mod(out[..., 0], 360.0)
        if self.dims == 2:
            lo, hi = self.elevation_range
            width = hi - lo
            e = np.mod(out[..., 1] - lo, 2.0 * width)
            out[..., 1] = lo + np.where(e > width, 2.0 * width - e, e)
        return out

    def difference(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        d = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
        d[..., 0] = -np.mod(-d[..., 0] + 180.0, 360.0) + 180.0
        return d


def check_vector(value: object, dims: int, what: str, names: tuple[str, ...]) -> np.ndarray:
    """A finite float vector of length ``dims``; ValueError naming ``what`` otherwise."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be a numeric vector {list(names)} in degrees, got {value!r}") from exc
    if arr.ndim > 1 or arr.size != dims:
        raise ValueError(f"{what} must have {dims} component(s) {list(names)} in degrees, got shape {arr.shape}")
    arr = arr.reshape(-1)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be finite, got {arr.tolist()}")
    return arr
