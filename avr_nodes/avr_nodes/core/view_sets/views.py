"""A view set's views as what the rest of the core uses: the model views on the model grid, the test views
between them, the recorded view nearest to a pose, and an environment over recorded views. ROS-free.

The paper's protocol for recorded images (section 6.3): the object model from one half of the images, the
training and the evaluation episodes on the other half, "so we avoid getting wrongly conditioned results by
working on images already appearing in the model representation".

- :func:`split_views`: the **model views** are the views on the scenario's model grid (each grid point of each
  class needs a view within ``tolerance`` degrees; else GridCoverageError names the gaps and a grid step that
  fits); the **test views** are the views farther than ``tolerance`` from every grid point. COIL's 72 views
  5 degrees apart with ``model_azimuth_step_deg: 10``: 36 model views, 36 test views half-way between them.
  Every k-th view: a model step of k times the views' spacing.
- :class:`NearestViews`: ``render(class_name, pose)``: the image of the class's recorded view nearest to the pose
  (1-D: the azimuth difference; 2-D: the angle between the viewing directions), like a renderer.
- :class:`ViewSetEnvironment`: the episode environment (``core.episode.RenderEnvironment``: commanded move plus
  the Gaussian motion noise, the image noise, view limits and travel, as everywhere) whose image is the recorded
  view nearest to the executed pose. Its ``true_pose`` is that view's pose (the pose the image was taken from:
  what a pose estimate is scored against); ``executed_pose`` is the continuous pose the moves carry on from, and
  ``pose_error_deg`` the distance between the two, at most half the spacing of the views it chooses from.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..angles import wrap_signed
from ..episode import RenderEnvironment
from ..model_build import GridCoverageError, grid_poses
from ..travel import TravelModel
from ..types import PoseSpace
from ..views import ViewLimits
from .reader import ViewSet, ViewSetError

__all__ = ["NearestViews", "ViewSetEnvironment", "pose_distance", "split_views", "view_spacing"]


def pose_distance(poses: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Degrees from ``pose`` (D,) to each of ``poses`` (N, D): the azimuth difference (1-D), the angle between
    the viewing directions (2-D, azimuth and elevation on the sphere)."""
    p = np.asarray(poses, dtype=np.float64)
    q = np.asarray(pose, dtype=np.float64).reshape(-1)
    if p.shape[1] == 1:
        return np.abs(wrap_signed(p[:, 0] - q[0]))
    az, el = np.radians(p[:, 0]), np.radians(p[:, 1])
    qa, qe = np.radians(q[0]), np.radians(q[1])
    cos = np.sin(el) * np.sin(qe) + np.cos(el) * np.cos(qe) * np.cos(az - qa)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def view_spacing(poses: np.ndarray) -> float:
    """The median azimuth gap between neighbouring views of one class (degrees; 360 for one view)."""
    az = np.unique(np.round(np.asarray(poses, dtype=np.float64)[:, 0], 6))
    if az.size < 2:
        return 360.0
    gaps = np.diff(np.concatenate([az, az[:1] + 360.0]))
    return float(np.median(gaps))


class NearestViews:
    """Recorded views of every class; ``render(class_name, pose)`` gives the nearest one's image (module doc).
    ``rng`` is there for the runners that reseed every image source per episode (recorded views draw nothing).
    ``intrinsics`` (per class (N, 4), NaN rows: none given): each view's ``ViewSet.intrinsics``."""

    def __init__(self, class_names: Sequence[str], poses: Sequence[np.ndarray], images: Sequence[np.ndarray],
                 settings: dict[str, Any], intrinsics: Sequence[np.ndarray] | None = None) -> None:
        self.class_names = tuple(class_names)
        self._poses = {n: np.asarray(p, dtype=np.float64) for n, p in zip(self.class_names, poses)}
        self._images = {n: np.asarray(i) for n, i in zip(self.class_names, images)}
        ks = [np.full((len(p), 4), np.nan) for p in poses] if intrinsics is None else intrinsics
        self._intrinsics = {n: np.asarray(k, dtype=np.float64).reshape(-1, 4) for n, k in zip(self.class_names, ks)}
        self._settings = dict(settings)
        self.rng = np.random.default_rng(0)

    def _check(self, class_name: str) -> None:
        if class_name not in self._poses:
            raise ValueError(f"class {class_name!r} is not in the view set (its classes: {', '.join(self.class_names)})")

    def poses(self, class_name: str) -> np.ndarray:
        """The recorded poses of a class (N, D)."""
        self._check(class_name)
        return self._poses[class_name].copy()

    def nearest(self, class_name: str, pose: np.ndarray) -> tuple[int, np.ndarray, float]:
        """(index, pose, distance in degrees) of the class's recorded view nearest to ``pose``."""
        self._check(class_name)
        d = pose_distance(self._poses[class_name], pose)
        i = int(np.argmin(d))
        return i, self._poses[class_name][i].copy(), float(d[i])

    def intrinsics(self, class_name: str, index: int) -> tuple[float, float, float, float] | None:
        """(fx, fy, cx, cy) of the class's view ``index`` at the model's size, None when the view set gave none."""
        self._check(class_name)
        k = self._intrinsics[class_name][index]
        return None if np.isnan(k).any() else (float(k[0]), float(k[1]), float(k[2]), float(k[3]))

    def render(self, class_name: str, pose: np.ndarray) -> np.ndarray:
        """The image (mono8) of the class's recorded view nearest to ``pose``."""
        return self._images[class_name][self.nearest(class_name, pose)[0]].copy()

    def settings(self) -> dict[str, Any]:
        """Where the views come from (enters the checksum of a model built from them)."""
        return dict(self._settings)

    def close(self) -> None:
        """Nothing to release (the interface of a renderer)."""

    @property
    def size(self) -> int:
        return sum(len(p) for p in self._poses.values())


def split_views(views: ViewSet, space: PoseSpace, azimuths: np.ndarray, elevations: np.ndarray | None,
                tolerance_deg: float | None = None, cover: bool = True) -> tuple[NearestViews, NearestViews | None]:
    """(model views, test views or None when every view is on the grid) of ``views`` for the model grid
    (module doc). ``tolerance_deg`` (default: 0.5, at most a quarter of the grid step): how far a model view may
    lie from its grid point. GridCoverageError names the grid points without a view and a step that fits;
    ``cover`` False (a model not built from the views): no such error, the model views are the views on the grid
    that have one."""
    az = np.asarray(azimuths, dtype=np.float64)
    step = 360.0 / az.size
    tol = min(0.5, step / 4.0) if tolerance_deg is None else float(tolerance_deg)
    grid = grid_poses(space, az, elevations)
    model_p, model_i, test_p, test_i, gaps = [], [], [], [], []
    for c, name in enumerate(views.class_names):
        idx = views.of_class(c)
        poses = views.poses[idx]
        d = np.stack([np.abs(wrap_signed(poses[:, 0] - g[0])) if space.dims == 1 else
                      np.maximum(np.abs(wrap_signed(poses[:, 0] - g[0])), np.abs(poses[:, 1] - g[1]))
                      for g in grid])  # (L, N) per-axis distance in degrees
        best = np.argmin(d, axis=1)
        missing = np.flatnonzero(d[np.arange(len(grid)), best] > tol)
        if missing.size and cover:
            where = ", ".join(", ".join(f"{v:g}" for v in grid[i]) for i in missing[:8])
            more = f", ... ({missing.size} in all)" if missing.size > 8 else ""
            gaps.append(f"class {name}: {missing.size} of {len(grid)} grid views have no view within {tol:g} deg "
                        f"(at {where}{more})")
            continue
        on_grid = np.min(d, axis=0) <= tol
        found = np.setdiff1d(np.arange(len(grid)), missing)
        model_i.append(idx[best[found]])
        model_p.append(grid[found])
        test_i.append(idx[~on_grid])
        test_p.append(poses[~on_grid])
    if gaps:
        spacing = min(view_spacing(views.poses[views.of_class(c)]) for c in range(len(views.class_names)))
        raise GridCoverageError(f"view set {views.source}: the views do not cover the model grid "
                                f"(model_azimuth_step_deg {step:g}): {'; '.join(gaps)}; set model_azimuth_step_deg to "
                                f"a multiple of the views' spacing ({spacing:g} deg), e.g. {2 * spacing:g}")
    base = {"source": "view set", "view_set": str(views.source), "layout": views.layout, "digest": views.digest}
    model = NearestViews(views.class_names, model_p, [views.images[i] for i in model_i],
                         {**base, "views": "model", "tolerance_deg": tol}, [views.intrinsics[i] for i in model_i])
    if all(len(i) == 0 for i in test_i):
        return model, None
    empty = [n for n, i in zip(views.class_names, test_i) if len(i) == 0]
    if empty:
        raise ViewSetError(f"view set {views.source}: class {empty[0]} has no view off the model grid (every view is "
                           "a model view); record views between the grid poses or set a coarser "
                           "model_azimuth_step_deg")
    test = NearestViews(views.class_names, test_p, [views.images[i] for i in test_i],
                        {**base, "views": "test", "tolerance_deg": tol}, [views.intrinsics[i] for i in test_i])
    return model, test


class ViewSetEnvironment(RenderEnvironment):
    """The episode environment over recorded views (module doc): ``RenderEnvironment`` with the nearest recorded
    view of :class:`NearestViews` as its image; ``true_pose`` the shown view's pose."""

    def __init__(self, views: NearestViews, space: PoseSpace, motion_sigma: float | Sequence[float] = 1.0,
                 rng: np.random.Generator | int | None = None, image_noise_sigma: float = 0.0,
                 travel: TravelModel | None = None, limits: ViewLimits | None = None) -> None:
        super().__init__(views.render, views.class_names, space, motion_sigma=motion_sigma, rng=rng,
                         image_noise_sigma=image_noise_sigma, travel=travel, limits=limits)
        self.recorded = views
        self._shown: np.ndarray | None = None
        self.shown_index = -1  # the index of the shown view among its class's (NearestViews.intrinsics)
        self.pose_error_deg = 0.0

    def _image(self) -> np.ndarray:
        assert self._class is not None and self._pose is not None
        self.shown_index, self._shown, self.pose_error_deg = self.recorded.nearest(self.class_names[self._class],
                                                                                   self._pose)
        return super()._image()

    @property
    def shown_intrinsics(self) -> tuple[float, float, float, float] | None:
        """(fx, fy, cx, cy) of the view shown last (None: the view set gave none; the scenario's fov then)."""
        if self._class is None or self.shown_index < 0:
            raise RuntimeError("ViewSetEnvironment.shown_intrinsics read before reset")
        return self.recorded.intrinsics(self.class_names[self._class], self.shown_index)

    @property
    def true_pose(self) -> np.ndarray:
        """The pose of the recorded view shown last (the image's pose)."""
        if self._shown is None:
            raise RuntimeError("ViewSetEnvironment.true_pose read before reset")
        return self._shown.copy()

    @property
    def executed_pose(self) -> np.ndarray:
        """The pose the executed moves reached (commanded moves plus motion noise), continuous."""
        return super().true_pose
