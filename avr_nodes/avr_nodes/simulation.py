"""The simulation package, found by entry point: its renderer, environment, object sets and nodes.

avr_nodes imports no simulator. A simulation package (this repository's ``sim/``, or another) registers what
avr_nodes runs in the entry point group ``avr.simulation`` (``ENTRY_POINT_GROUP``), one entry point per part
(``PARTS``):

- ``model_view_renderer``: a class ``(object_set, width=, height=, fov_deg=, radius=, background=, cache_dir=,
  fixed_elevation=, elevation_range=, object_shift_px=, seed=)`` of :class:`ModelViews`;
- ``simulator``: the arm simulator class ``(**simulator_arguments(settings), cache_dir=, rng=)`` of
  :class:`SimulatorEnvironment`; ``simulator_arguments``: the simulator node's parameters -> its keywords;
- ``object_set``: ``name or YAML path -> object set`` (:class:`ObjectSetInfo`; ValueError naming the known sets);
- ``simulator_node`` / ``robot_node``: the rclpy node classes of its ``simulator`` and ``robot`` executables
  (``simulator_node(context=, parameter_overrides=)``, ``robot_node(settings, context=)``).

The distribution that registers them is the ROS package whose executables run the simulator
(:func:`package`: ``ros2 run <package> simulator``). The entry points are read at each call (``importlib.metadata``
over ``sys.path``: the colcon workspace's egg-info once sourced, else the venv's editable install of ``sim/`` that
``make bootstrap`` makes); a part's module is imported only when it is asked for. None installed, a part that
cannot be imported, or parts from two packages: :class:`SimulationMissingError` (an ImportError), one line saying
what is missing and what to do. Nothing here imports rclpy.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from importlib.metadata import EntryPoint, entry_points
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from .core.protocols import SeededEnvironment

if TYPE_CHECKING:
    from rclpy.node import Node

__all__ = ["ENTRY_POINT_GROUP", "PARTS", "ModelViews", "ObjectSetInfo", "SimulationMissingError",
           "SimulatorEnvironment", "model_view_renderer", "modules", "object_set", "package", "robot_node", "simulator",
           "simulator_arguments", "simulator_node"]

#: the entry point group of the simulation package
ENTRY_POINT_GROUP = "avr.simulation"
#: the entry point names avr_nodes looks up in it
PARTS = ("model_view_renderer", "simulator", "simulator_arguments", "object_set", "simulator_node", "robot_node")

#: what to do when there is none (the workspace's sim/ registers the group when built)
HOW_TO_INSTALL = ("build the workspace (`make bootstrap`, or cd ros2_ws && colcon build --symlink-install) and "
                  "source ros2_ws/install/setup.bash")


class SimulationMissingError(ImportError):
    """No simulation package, a part of it that cannot be imported, or parts from two packages; one line."""


class ModelViews(Protocol):
    """A model-view renderer: ``render(class_name, pose) -> image`` on the object set's classes."""

    rng: np.random.Generator

    @property
    def class_names(self) -> tuple[str, ...]: ...

    def render(self, class_name: str, pose: np.ndarray | Sequence[float]) -> np.ndarray: ...

    def settings(self) -> dict[str, Any]: ...

    def close(self) -> None: ...


class SimulatorEnvironment(SeededEnvironment, Protocol):
    """The arm simulator as an episode's environment (its pybullet client closed by ``close``)."""

    def close(self) -> None: ...


class ObjectSetInfo(Protocol):
    """What avr_nodes reads of an object set: its classes and the hemisphere centre's height (m)."""

    @property
    def class_names(self) -> tuple[str, ...]: ...

    @property
    def centre_height(self) -> float: ...


def _group() -> dict[str, EntryPoint]:
    """The group's entry points on ``sys.path`` now, by name; SimulationMissingError when two packages give it."""
    group = list(entry_points(group=ENTRY_POINT_GROUP))
    packages = sorted({_distribution(ep) for ep in group})
    if len(packages) > 1:
        raise SimulationMissingError(
            f"two simulation packages are installed ({', '.join(packages)}: entry point group {ENTRY_POINT_GROUP}); "
            "uninstall one or leave it off the Python path")
    return {ep.name: ep for ep in group}


def _distribution(ep: EntryPoint) -> str:
    return ep.dist.name if ep.dist is not None else "an unknown package"


def _load(part: str, what: str) -> Any:
    """The object of entry point ``part``; SimulationMissingError saying ``what`` needs it and what to do."""
    ep = _group().get(part)
    if ep is None:
        raise SimulationMissingError(
            f"{what} needs a simulation package (entry point {part!r} in group {ENTRY_POINT_GROUP}, e.g. this "
            f"repository's sim/), and none is installed: {HOW_TO_INSTALL}")
    try:
        return ep.load()
    except Exception as exc:  # whatever its import raises (a missing pybullet): one line naming it
        raise SimulationMissingError(
            f"{what} needs the simulation package {_distribution(ep)} ({ep.value}), which cannot be imported "
            f"({type(exc).__name__}: {exc}); install its requirements (requirements/) and {HOW_TO_INSTALL}"
        ) from exc


def package() -> str | None:
    """The ROS package of the simulator's executables (the distribution registering the group); None: none."""
    found = _group()
    return _distribution(next(iter(found.values()))) if found else None


def modules() -> tuple[str, ...]:
    """The top-level modules the simulation package's entry points name (none imported; empty: none)."""
    return tuple(sorted({ep.module.partition(".")[0] for ep in _group().values()}))


def model_view_renderer(what: str = "rendering the model views") -> Callable[..., ModelViews]:
    """The model-view renderer class."""
    return _load("model_view_renderer", what)


def simulator(what: str = "the 'sim' environment") -> Callable[..., SimulatorEnvironment]:
    """The arm simulator class."""
    return _load("simulator", what)


def simulator_arguments(settings: Mapping[str, Any], what: str = "the 'sim' environment") -> dict[str, Any]:
    """The simulator's keywords for the simulator node's parameters ``settings``."""
    return dict(_load("simulator_arguments", what)(settings))


def object_set(name: str, what: str | None = None) -> ObjectSetInfo:
    """The simulation package's object set ``name`` (a built-in name or a YAML path)."""
    return _load("object_set", what or f"the object set {name!r}")(name)


def simulator_node(what: str = "the simulator node") -> Callable[..., Node]:
    """The simulator node class (``simulator_node(context=, parameter_overrides=)``)."""
    return _load("simulator_node", what)


def robot_node(what: str = "the stand-in robot") -> Callable[..., Node]:
    """The stand-in robot node class (``robot_node(settings, context=)``)."""
    return _load("robot_node", what)
