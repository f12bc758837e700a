"""A timed joint trajectory played back as a joint trajectory controller does. ROS-free.

Between two points the joints move on the cubic Hermite curve through both positions with both velocities (when
the trajectory gives velocities), else on the straight line; before the first point (when its time is after the
start) from the state at the start (position and velocity) to it; after the last point they stay there. Times
are scaled by ``time_scale`` (velocities divided by it, so that the curve keeps its shape); ``time_scale`` 0 jumps
to the final point at once.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Playback:
    """Knots at ``times`` (K,) seconds from the start (``times[0] == 0``), ``positions`` (K, n), ``velocities``
    (K, n) or None (straight lines between the knots)."""

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None

    @classmethod
    def from_points(cls, start_q: np.ndarray, start_v: np.ndarray | None, times: np.ndarray,
                    positions: np.ndarray, velocities: np.ndarray | None, time_scale: float = 1.0) -> Playback:
        """The motion from the state at the start (``start_q``, ``start_v``; None: at rest) through the points
        (``times`` (N,) strictly increasing >= 0, ``positions`` (N, n), ``velocities`` (N, n) or None)."""
        t = np.asarray(times, np.float64) * float(time_scale)
        q = np.atleast_2d(np.asarray(positions, np.float64))
        v = None if velocities is None else np.atleast_2d(np.asarray(velocities, np.float64))
        if t.ndim != 1 or q.shape[0] != t.size or (v is not None and v.shape != q.shape) or t.size == 0:
            raise ValueError(f"a playback needs N times and N x n positions (and velocities), got {t.shape}, "
                             f"{q.shape}, {None if v is None else v.shape}")
        if time_scale <= 0.0:
            return cls(np.zeros(1), q[-1:].copy(), None)
        if v is not None:
            v = v / float(time_scale)
        if t[0] > 0.0:  # the segment from the start state to the first point
            t = np.concatenate([[0.0], t])
            q = np.vstack([np.asarray(start_q, np.float64).reshape(1, -1), q])
            if v is not None:
                v0 = np.zeros(q.shape[1]) if start_v is None else np.asarray(start_v, np.float64).reshape(-1)
                v = np.vstack([v0.reshape(1, -1), v])
        return cls(t, q, v)

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    @property
    def final(self) -> np.ndarray:
        return self.positions[-1].copy()

    def _segment(self, t: float) -> tuple[int, float, float]:
        """(index of the segment's first knot, its length h, the fraction s in [0, 1]) at time ``t``."""
        i = int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, self.times.size - 2))
        h = float(self.times[i + 1] - self.times[i])
        return i, h, float(np.clip((t - self.times[i]) / h, 0.0, 1.0))

    def at(self, t: float) -> np.ndarray:
        """The joint positions ``t`` seconds after the start."""
        if self.times.size == 1 or t >= self.times[-1]:
            return self.final
        if t <= 0.0:
            return self.positions[0].copy()
        i, h, s = self._segment(t)
        p0, p1 = self.positions[i], self.positions[i + 1]
        if self.velocities is None:
            return p0 + s * (p1 - p0)
        v0, v1 = self.velocities[i], self.velocities[i + 1]
        s2, s3 = s * s, s * s * s
        return ((2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * h * v0 + (-2 * s3 + 3 * s2) * p1
                + (s3 - s2) * h * v1)

    def velocity(self, t: float) -> np.ndarray:
        """The joint velocities ``t`` seconds after the start (0 before the start and after the end)."""
        n = self.positions.shape[1]
        if self.times.size == 1 or t >= self.times[-1] or t < 0.0:
            return np.zeros(n)
        i, h, s = self._segment(t)
        p0, p1 = self.positions[i], self.positions[i + 1]
        if self.velocities is None:
            return (p1 - p0) / h
        v0, v1 = self.velocities[i], self.velocities[i + 1]
        s2 = s * s
        return ((6 * s2 - 6 * s) * (p0 - p1) / h + (3 * s2 - 4 * s + 1) * v0 + (3 * s2 - 2 * s) * v1)
