"""Synthetic renderers shared by the core tests (no pybullet)."""
from __future__ import annotations

import numpy as np


class SyntheticRenderer:
    """Images whose content depends smoothly (and uniquely) on azimuth, elevation and class."""

    def __init__(self, class_names, size=32, seed=0):
        rng = np.random.default_rng(seed)
        self.index = {n: i for i, n in enumerate(class_names)}
        # smooth random patterns: low-frequency cosines, 5 per class
        y, x = np.mgrid[0:size, 0:size] / size
        pats = []
        for _ in class_names:
            ps = []
            for _ in range(5):
                fx, fy, ph = rng.uniform(0.5, 2.5), rng.uniform(0.5, 2.5), rng.uniform(0, 2 * np.pi)
                ps.append(np.cos(2 * np.pi * (fx * x + fy * y) + ph))
            pats.append(np.stack(ps))
        self.patterns = np.stack(pats)

    def __call__(self, name, pose):
        p = self.patterns[self.index[name]]
        pose = np.asarray(pose, dtype=float).reshape(-1)
        t = np.deg2rad(pose[0])
        img = 0.5 + 0.15 * (np.cos(t) * p[0] + np.sin(t) * p[1]) + 0.08 * (np.cos(2 * t) * p[2] + np.sin(2 * t) * p[3])
        if pose.size == 2:
            img = img + 0.1 * (pose[1] - 45.0) / 35.0 * p[4]
        return np.clip(np.round(img * 255), 0, 255).astype(np.uint8)


def clutter_scene() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Two objects on a uniform grey background (64 x 64, 8 x 8 blocks): A is a textured square in the
    centre; B has another texture there and a textured side panel (one block column). Returns (A, B, the
    observation of A on clutter -- texture everywhere else -- with slight noise, A with the same noise)."""
    def tex(seed: int, shape: tuple[int, int]) -> np.ndarray:
        return np.random.default_rng(seed).uniform(0.0, 1.0, shape)

    a = np.full((64, 64), 0.5)
    a[24:40, 24:40] = tex(1, (16, 16))
    b = np.full((64, 64), 0.5)
    b[24:40, 24:40] = tex(2, (16, 16))
    b[:, :8] = tex(3, (64, 8))
    noise = np.random.default_rng(5).normal(0.0, 0.01, a.shape)
    cluttered = tex(4, (64, 64))
    cluttered[24:40, 24:40] = a[24:40, 24:40]
    return a, b, cluttered + noise, a + noise


def wrap180(x):
    """Angles (degrees) wrapped to [-180, 180)."""
    return (np.asarray(x) + 180.0) % 360.0 - 180.0


class MarkToy:
    """A 1-D toy task for the policies: two classes A/B whose 'image' is the 3-vector (cos az, sin az,
    +-v(az)), where the mark v is visible only within ``mark_width`` degrees (a Gaussian window) around
    ``mark_at``; A shows +v, B -v. It is its own renderer and observation model (Gaussian, ``sigma``)."""

    names = ("A", "B")

    def __init__(self, sigma: float, mark_width: float, mark_at: float = 180.0) -> None:
        self.sigma, self.mark_width, self.mark_at = float(sigma), float(mark_width), float(mark_at)

    def mean(self, classes, poses):
        az = np.deg2rad(np.asarray(poses, dtype=np.float64).reshape(-1, 1)[:, 0])
        vis = np.exp(-0.5 * (wrap180(np.rad2deg(az) - self.mark_at) / self.mark_width) ** 2)
        sign = np.where(np.asarray(classes).reshape(-1) == 0, 1.0, -1.0)
        return np.column_stack([np.cos(az), np.sin(az), sign * vis])

    def render(self, class_name, pose):
        return self.mean(np.array([self.names.index(class_name)]), np.asarray(pose).reshape(1, -1))[0]

    def observe(self, image):
        return np.asarray(image, dtype=np.float64)

    def log_likelihood(self, features, classes, poses):
        d = self.mean(classes, poses) - features[None, :]
        return -0.5 * np.sum(d * d, axis=1) / self.sigma**2

    def expected_features(self, classes, poses):
        return self.mean(classes, poses)

    def first_view_belief(self, particle_filter, pose: float, class_name: str = "A"):
        """The belief of ``particle_filter`` after one view of ``class_name`` at ``pose`` (no move before it)."""
        f = self.observe(self.render(class_name, [pose]))
        particle_filter.step(None, lambda c, p: self.log_likelihood(f, c, p))
        return particle_filter.belief
