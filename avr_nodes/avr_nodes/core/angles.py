"""Angles in degrees: the one azimuth wrap, the one signed (move / difference) wrap, the elevation reflection
and the circular mean, used by every part of the core.

- :func:`wrap_azimuth`: an azimuth (or a forward angular gap) into ``[0, 360)`` with ``np.mod``; ``strict=True``
  also maps the one rounding case ``np.mod(-1e-20, 360) == 360.0`` to 0 (for k-d tree boxes that must not
  see 360).
- :func:`wrap_signed`: a signed azimuth difference into ``(-180, 180]`` (moves, pose differences); with
  ``lower_closed=True`` into ``[-180, 180)`` (the nearest image of a wrapped window, ``density``).
- :func:`wrap_move`: a move or pose-difference vector (``[..., d_azimuth(, d_elevation)]``) with its azimuth
  component wrapped by :func:`wrap_signed`; the other components unchanged.
- :func:`reflect_into_band`: an elevation reflected (not clipped) into ``[lo, hi]``.
- :func:`circular_mean`: the azimuth of summed (weighted) sines and cosines, in ``[0, 360)``.

The numpy expressions are the ones the core always used, so results are bit-identical. Nothing here
imports rclpy.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["AZIMUTH", "ELEVATION", "circular_mean", "reflect_into_band", "wrap_azimuth", "wrap_move",
           "wrap_signed"]

AZIMUTH = 0
ELEVATION = 1


def wrap_azimuth(azimuth: ArrayLike, strict: bool = False) -> np.ndarray:
    """Azimuth(s) in degrees into ``[0, 360)`` (``np.mod``, keeping the input's float type).

    ``strict``: the input as float64, and values that rounding leaves at exactly 360 set to 0.
    """
    if not strict:
        return np.mod(azimuth, 360.0)
    a = np.mod(np.asarray(azimuth, dtype=np.float64), 360.0)
    a[a >= 360.0] = 0.0  # np.mod(-1e-20, 360) == 360.0
    return a


def wrap_signed(delta: ArrayLike, lower_closed: bool = False) -> np.ndarray:
    """A signed azimuth difference in degrees into ``(-180, 180]``, or ``[-180, 180)`` with ``lower_closed``."""
    if lower_closed:
        return np.mod(np.asarray(delta) + 180.0, 360.0) - 180.0
    return -np.mod(-np.asarray(delta) + 180.0, 360.0) + 180.0


def wrap_move(move: ArrayLike) -> np.ndarray:
    """A copy of a move / pose difference (``[..., D]``, float64) with its azimuth in ``(-180, 180]``."""
    a = np.array(move, dtype=np.float64, copy=True)
    a[..., AZIMUTH] = wrap_signed(a[..., AZIMUTH])
    return a


def reflect_into_band(elevation: ArrayLike, lo: float, hi: float) -> np.ndarray:
    """Elevation(s) in degrees reflected at the band edges into ``[lo, hi]`` (unbiased near the edges)."""
    width = hi - lo
    e = np.mod(np.asarray(elevation) - lo, 2.0 * width)
    return lo + np.where(e > width, 2.0 * width - e, e)


def circular_mean(sin_sum: ArrayLike, cos_sum: ArrayLike) -> np.ndarray:
    """The azimuth in degrees ``[0, 360)`` of (weighted) sums of sines and cosines."""
    return wrap_azimuth(np.rad2deg(np.arctan2(sin_sum, cos_sum)))
