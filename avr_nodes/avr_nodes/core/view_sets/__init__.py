"""Recorded view sets (a folder of photographs with known poses) in place of meshes and a renderer. ROS-free.

A scenario's ``view_set: FOLDER_OR_MANIFEST`` (``core.scenario``) makes the classes and the poses come from the
view set, and no object set or mesh is read (``avr_nodes.assembly.Pipeline`` asks :func:`recorded` and
:func:`pipeline_classes`) for the uses it serves (``view_set_uses``, default all three; ``uses``):

- ``model``: the object model from the model views (the views on the model grid), as ``build_model`` does from
  bags;
- ``training`` and ``evaluation`` (:func:`scenario_environment`): episodes over the test views (the views off
  the model grid, which a model from the view set does not use: the paper's protocol of section 6.3), the image
  of each step the recorded view nearest to the executed pose (``views.ViewSetEnvironment``), with the
  scenario's motion noise.

``reader`` reads the two layouts (COIL, manifest) with one-line errors; ``views`` splits model and test views and
looks up the nearest view. A view set is read once per process and scenario image settings (:func:`load`).
"""
from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..travel import TravelModel
from ..types import PoseSpace
from . import uses
from .reader import ImageRule, ViewSet, ViewSetError, read_view_set
from .views import NearestViews, ViewSetEnvironment, split_views

if TYPE_CHECKING:
    from ..scenario import Scenario

__all__ = ["ImageRule", "NearestViews", "ViewSet", "ViewSetEnvironment", "ViewSetError", "experience_key",
           "image_rule", "load", "pipeline_classes", "read_view_set", "recorded", "scenario_environment",
           "scenario_views", "split_views", "uses"]


def image_rule(s: Scenario) -> ImageRule:
    """What the scenario's model takes: its image size, field of view and pose space."""
    return ImageRule(int(s.image_width), int(s.image_height), float(s.fov_deg), int(s.dims),
                     (float(s.elevation_min_deg), float(s.elevation_max_deg)), float(s.fixed_elevation_deg))


def _stamp(path: Path) -> tuple[int, ...]:
    """Modification times of the view set's folder and files (a changed folder is read again)."""
    paths = [path, *(sorted(path.iterdir()) if path.is_dir() else [])]
    return tuple(p.stat().st_mtime_ns for p in paths if p.exists())


@functools.lru_cache(maxsize=4)
def _load(path: str, rule: ImageRule, stamp: tuple[int, ...]) -> ViewSet:
    return read_view_set(path, rule)


def load(s: Scenario) -> ViewSet:
    """The scenario's view set (read once per process while its files are unchanged)."""
    path = Path(s.view_set).expanduser()
    return _load(str(path), image_rule(s), _stamp(path) if path.exists() else ())


@functools.lru_cache(maxsize=8)
def _split(views: ViewSet, dims: int, band: tuple[float, float], azimuths: tuple[float, ...],
           elevations: tuple[float, ...] | None, cover: bool) -> tuple[NearestViews, NearestViews | None]:
    return split_views(views, PoseSpace(dims, band), np.array(azimuths),
                       None if elevations is None else np.array(elevations), cover=cover)


def scenario_views(s: Scenario, which: str = "model") -> NearestViews:
    """The scenario's ``model`` views (on its model grid) or ``test`` views (the others); ViewSetError when the view
    set has no test views, GridCoverageError when it does not cover the grid (only when it serves the model)."""
    el = s.model_elevations()
    model, test = _split(load(s), int(s.dims), (float(s.elevation_min_deg), float(s.elevation_max_deg)),
                         tuple(float(a) for a in s.model_azimuths()), None if el is None else tuple(map(float, el)),
                         uses.serves(s, "model"))
    if which == "model":
        return model
    if which != "test":
        raise ValueError(f"which must be 'model' or 'test', got {which!r}")
    if test is None:
        raise ViewSetError(f"view set {s.view_set}: every view lies on the model grid (model_azimuth_step_deg "
                           f"{s.model_azimuth_step_deg:g}), none is left for the episodes; set model_azimuth_step_deg "
                           "to twice the views' spacing (the model from every other view)")
    return test


def scenario_environment(s: Scenario, rng: np.random.Generator | int | None,
                         travel: TravelModel | None = None) -> ViewSetEnvironment:
    """The episode environment of a view-set scenario (training and evaluation): the test views, the scenario's
    motion noise, image noise and view limits."""
    return ViewSetEnvironment(scenario_views(s, "test"), s.space, motion_sigma=s.motion_sigma_deg, rng=rng,
                              image_noise_sigma=s.image_noise_sigma, travel=travel, limits=s.view_limits())


def recorded(s: Scenario, use: str) -> NearestViews | None:
    """The views a use takes from the scenario's view set (the model views for ``model``, the test views for
    ``training`` and ``evaluation``: what their images come from); None when the view set does not serve it."""
    if not uses.serves(s, use):
        return None
    return scenario_views(s, "model" if use == "model" else "test")


def pipeline_classes(s: Scenario, file_classes: Sequence[str] | None,
                     object_set_classes: Callable[[str], tuple[str, ...]]) -> tuple[str, ...]:
    """The classes of a view-set scenario (the view set's), after ``uses.check_classes`` (the uses it leaves out
    must work with them: a model file or object set of the same classes)."""
    names = load(s).class_names
    uses.check_classes(s, names, file_classes, object_set_classes)
    return names


def experience_key(s: Scenario) -> dict[str, str]:
    """What a view-set scenario adds to its experience bases' configuration (``uses.experience_key``)."""
    return uses.experience_key(s, lambda: load(s).digest)
