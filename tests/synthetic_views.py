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
