"""The three uses of a view set, each selectable (scenario key ``view_set_uses``). ROS-free.

- ``model``: the object model from the view set's model views (else: rendered from the object
  set's meshes, or the scenario's ``model_file``);
- ``training``: the experience base trained on episodes over the recorded test views (else: over
  rendered views of the object set, on the uniform background);
- ``evaluation``: the experiments' episodes and the planner's graph (``nodes.view_set_camera`` in
  place of the simulator) over the recorded test views (else: rendered, the simulation package's simulator).

A use the view set does not serve renders the object set, so its classes must be the view set's,
in the same order (a class index means one object everywhere); a model from ``model_file`` must
have them too, and a ``model_file`` beside the use ``model`` would give the model twice.
:func:`check_classes` refuses such a scenario in one line naming the fix. Without a ``view_set``
every use is the object set's.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from ..scenario import VIEW_SET_USES
from .reader import ViewSetError

if TYPE_CHECKING:
    from ..scenario import Scenario

__all__ = ["USES", "check_classes", "experience_key", "rendered_uses", "serves", "serves_params"]

#: the uses of a view set, in the order of a scenario's default ``view_set_uses``
USES = VIEW_SET_USES


def _check(use: str) -> None:
    if use not in USES:
        raise ValueError(f"unknown view-set use {use!r}; the uses are {', '.join(USES)}")


def serves(s: Scenario, use: str) -> bool:
    """Whether the scenario's view set serves ``use`` (False without a view set)."""
    _check(use)
    return bool(s.view_set) and use in s.view_set_uses


def serves_params(params: Mapping[str, Any], use: str) -> bool:
    """:func:`serves` of a scenario's parameters (``Scenario.to_params``: ``view_set_uses`` left
    out at its default, every use)."""
    _check(use)
    return bool(params.get("view_set")) and use in tuple(params.get("view_set_uses") or USES)


def rendered_uses(s: Scenario) -> tuple[str, ...]:
    """The uses of a view-set scenario that render the object set (a model from ``model_file``
    renders nothing)."""
    return tuple(u for u in USES if not serves(s, u) and not (u == "model" and s.model_file))


def check_classes(s: Scenario, views: Sequence[str], file_classes: Sequence[str] | None,
                  object_set_classes: Callable[[str], tuple[str, ...]]) -> None:
    """ViewSetError (one line, the fix) when a use a view-set scenario leaves out cannot work with
    the view set's classes ``views``: a ``model_file`` beside the use ``model``, or a model file
    (``file_classes``) or object set (``object_set_classes``, called only when a use renders it)
    whose classes are not the view set's."""
    views = tuple(views)
    where = f"scenario {s.name!r}"
    if s.model_file and serves(s, "model"):
        raise ViewSetError(f"{where}: model_file {s.model_file} and view_set_uses 'model' both "
                           "give the object model; leave model out of view_set_uses (the model "
                           "from the file) or model_file out (the model from the view set)")
    if file_classes is not None and tuple(file_classes) != views:
        raise ViewSetError(f"{where}: model_file {s.model_file} has the classes "
                           f"{', '.join(file_classes)}, the view set {s.view_set} "
                           f"{', '.join(views)}; build the model from the view set (add model to "
                           "view_set_uses, leave model_file out) or use a model of its classes")
    rendered = rendered_uses(s)
    if rendered:
        have = tuple(object_set_classes(s.object_set))
        if have != views:
            raise ViewSetError(f"{where}: view_set_uses leaves out {', '.join(rendered)}, which "
                               f"then render(s) the object set {s.object_set!r}, whose classes "
                               f"({', '.join(have)}) are not the view set's ({', '.join(views)}); "
                               f"add {' and '.join(rendered)} to view_set_uses or set object_set "
                               "to an object set of the view set's objects, same class names")


def experience_key(s: Scenario, digest: Callable[[], str]) -> dict[str, str]:
    """What an experience base of a view-set scenario adds to its configuration (its cache key):
    where its training episodes' images come from (``digest``: the view set's); nothing without a
    view set."""
    if not s.view_set:
        return {}
    source = f"view set {digest()}" if serves(s, "training") else f"object set {s.object_set}"
    return {"training_views": source}
