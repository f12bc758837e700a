"""Core types shared by every component: the pose space and the belief (particle set).

Conventions (the whole core follows them; avr_interfaces converts at the ROS boundary):

- Angles are in degrees inside the core. Messages carry radians (REP 103).
- A pose is a vector ``[azimuth]`` (1-D, a circle) or ``[azimuth, elevation]`` (2-D, a
  hemisphere band). Azimuth is periodic in ``[0, 360)``; elevation is bounded to
  ``PoseSpace.elevation_range`` (default 10..80 degrees) and is not periodic.
- A camera move (action) has the same layout: ``[d_azimuth]`` or ``[d_azimuth, d_elevation]``.
- The one rule for moves (every environment and driver): the pose after a move is ``PoseSpace.wrap(pose +
  move)``; a target that leaves the band is executed to the reflected pose, never refused. Only real faults
  are refused (``PoseSpace.check_move``: wrong dims, non-finite, more than ``MAX_MOVE_DEG`` on an axis).
- Pose arrays have shape ``(M, D)``; classes are integer indices into ``class_names``.

Nothing here imports rclpy.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .angles import AZIMUTH, ELEVATION, reflect_into_band, wrap_azimuth, wrap_move

__all__ = ["AZIMUTH", "ELEVATION", "MAX_MOVE_DEG", "Belief", "PoseSpace"]

#: the largest move component (degrees) an environment executes: more than a full turn is no camera move (a
#: policy's moves lie in (-180, 180] in azimuth and within the band's width in elevation) but a fault, e.g.
#: radians and degrees mixed up
MAX_MOVE_DEG = 360.0


@dataclass(frozen=True)
class PoseSpace:
    """The continuous part of the state: a circle (dims=1) or a hemisphere band (dims=2)."""

    dims: int = 1
    elevation_range: tuple[float, float] = (10.0, 80.0)

    def __post_init__(self) -> None:
        if self.dims not in (1, 2):
            raise ValueError(f"PoseSpace.dims must be 1 (azimuth) or 2 (azimuth, elevation), got {self.dims}")
        lo, hi = self.elevation_range
        if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 <= lo < hi <= 90.0):
            raise ValueError(f"PoseSpace.elevation_range must satisfy 0 <= lo < hi <= 90 degrees, got {self.elevation_range}")

    def wrap(self, poses: np.ndarray) -> np.ndarray:
        """Bring poses into the space: azimuth modulo 360, elevation reflected into its band.

        Reflection (not clipping) keeps a Gaussian motion model unbiased near the band edges. This is the one
        rule for moves that leave the space: an environment executes ``pose + move`` to ``wrap(pose + move)``
        (``core.episode.RenderEnvironment``, the simulation package's simulator and its node; the particle
        filter's Eq. 15 prediction alike), it never refuses such a move.
        """
        out = np.array(poses, dtype=np.float64, copy=True)
        out[..., AZIMUTH] = wrap_azimuth(out[..., AZIMUTH])
        if self.dims == 2:
            lo, hi = self.elevation_range
            out[..., ELEVATION] = reflect_into_band(out[..., ELEVATION], lo, hi)
        return out

    def difference(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Signed pose difference a - b, azimuth in (-180, 180] (``angles.wrap_move``)."""
        return wrap_move(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64))

    def _vector(self, value: np.ndarray, what: str) -> np.ndarray:
        """A finite float64 vector of ``dims`` components; ValueError naming ``what`` otherwise."""
        v = np.asarray(value, dtype=np.float64).reshape(-1)
        if v.shape != (self.dims,):
            raise ValueError(f"{what} must have {self.dims} component(s) {self.axis_names}, got shape {np.shape(value)}")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{what} must be finite, got {v.tolist()}")
        return v

    def per_axis(self, value: float | Sequence[float] | np.ndarray, what: str) -> np.ndarray:
        """A non-negative scalar (every axis) or one value per axis as (D,) float64, e.g. a motion sigma in
        degrees; ValueError naming ``what`` otherwise."""
        sig = np.asarray(value, dtype=np.float64).reshape(-1)
        if sig.size == 1:
            sig = np.full(self.dims, float(sig[0]))
        if sig.shape != (self.dims,) or not np.all(np.isfinite(sig)) or np.any(sig < 0):
            raise ValueError(f"{what} must be a non-negative scalar or {self.dims} values in degrees "
                             f"{self.axis_names}, got {np.asarray(value).tolist()}")
        return sig

    def contains(self, pose: np.ndarray) -> bool:
        """Whether a pose vector's elevation lies in the band (1e-9 deg tolerance; always True in 1-D)."""
        if self.dims == 1:
            return True
        lo, hi = self.elevation_range
        return bool(lo - 1e-9 <= float(np.asarray(pose, dtype=np.float64).reshape(-1)[ELEVATION]) <= hi + 1e-9)

    def check_pose(self, pose: np.ndarray) -> np.ndarray:
        """Validate one pose vector; raise ValueError saying what is wrong."""
        p = self._vector(pose, "pose")
        if not self.contains(p):
            lo, hi = self.elevation_range
            raise ValueError(f"elevation {p[ELEVATION]:.3f} deg is outside the allowed band [{lo}, {hi}] deg")
        return p

    def check_action(self, action: np.ndarray) -> np.ndarray:
        """Validate one move vector; raise ValueError saying what is wrong."""
        return self._vector(action, "move")

    def check_move(self, action: np.ndarray) -> np.ndarray:
        """A move an environment executes: ``check_action`` and no component beyond ``MAX_MOVE_DEG``. Its target
        may leave the band (it is reflected, see ``wrap``); ValueError saying what is wrong otherwise."""
        a = self.check_action(action)
        if np.any(np.abs(a) > MAX_MOVE_DEG):
            raise ValueError(f"move {a.tolist()} deg has a component beyond +-{MAX_MOVE_DEG:g} deg: no camera move is "
                             f"that large (radians for degrees? moves are in degrees in the core, radians in messages)")
        return a

    @property
    def axis_names(self) -> tuple[str, ...]:
        return ("azimuth", "elevation")[: self.dims]


@dataclass
class Belief:
    """A weighted particle set over (class, pose): the RL state s_t of the paper (Eq. 18)."""

    class_names: tuple[str, ...]
    classes: np.ndarray  # (M,) int64 indices into class_names
    poses: np.ndarray  # (M, D) float64 degrees
    weights: np.ndarray  # (M,) float64, sum 1
    space: PoseSpace = field(default_factory=PoseSpace)

    def __post_init__(self) -> None:
        self.class_names = tuple(self.class_names)
        self.classes = np.asarray(self.classes, dtype=np.int64)
        self.poses = np.asarray(self.poses, dtype=np.float64).reshape(len(self.classes), -1)
        self.weights = np.asarray(self.weights, dtype=np.float64)

    @property
    def n_classes(self) -> int:
        return len(self.class_names)

    @property
    def size(self) -> int:
        return int(self.classes.shape[0])

    def validate(self) -> Belief:
        """Raise ValueError naming the defect; return self when the belief is well formed.

        Called wherever a belief enters a component (several times per view), so it reads each array once or
        twice with ndarray methods; the messages of a defect are worked out only when there is one.
        """
        m = self.size
        if m == 0:
            raise ValueError("belief has no particles")
        if self.poses.shape != (m, self.space.dims):
            raise ValueError(f"belief poses must have shape ({m}, {self.space.dims}), got {self.poses.shape}")
        w = self.weights
        if w.shape != (m,):
            raise ValueError(f"belief weights must have shape ({m},), got {w.shape}")
        c = self.classes
        lo, hi = c.min(), c.max()
        if lo < 0 or hi >= self.n_classes:
            raise ValueError(f"belief class indices must lie in [0, {self.n_classes}), got [{lo}, {hi}]")
        if not (np.isfinite(w).all() and np.isfinite(self.poses).all()):
            raise ValueError("belief weights and poses must be finite")
        if (w < 0).any():
            raise ValueError("belief weights must be non-negative")
        total = float(w.sum())
        if not abs(total - 1.0) <= 1e-6:
            raise ValueError(f"belief weights must sum to 1, got {total:.6g}")
        return self

    def class_probabilities(self) -> np.ndarray:
        """Eq. 16: p(class) = sum of the weights of its particles. Shape (K,)."""
        return np.bincount(self.classes, weights=self.weights, minlength=self.n_classes)

    def copy(self) -> Belief:
        return Belief(self.class_names, self.classes.copy(), self.poses.copy(), self.weights.copy(), self.space)
