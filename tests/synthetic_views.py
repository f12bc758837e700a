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
