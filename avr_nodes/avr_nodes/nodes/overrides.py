"""Refusing parameter names that no node declares.

rclpy ignores an override (``-p name:=value``, a ``--params-file`` section that applies to the node,
the constructor's ``parameter_overrides``) of a parameter the node never declares: a misspelt ``-p
step_timout:=5.0`` used to run with the default timeout and no word. :func:`refuse_unknown` (called
by ``nodes.common.declare`` once a node has declared its parameters) raises a one-line
:class:`~avr_nodes.core.params.ParameterError` naming each such name and the closest declared one.

Two kinds of names are not unknown although the node does not declare them:

- the scenario schema's keys (``core.scenario``): a scenario file is a parameter file whose ``/**``
  section applies to every node (``--params-file cups.yaml``). One rule for them, never taken and
  ignored: the planner applies the ``-p KEY:=VALUE`` scenario keys of its command line and the
  ``/**`` keys of its ``--params-file`` to the scenario it loads (:func:`scenario_overrides`, like
  ``experiment --set``), so every node it hosts runs them; a node started on its own applies the
  scenario keys it was given to the scenario it loads (:func:`given_scenario_values`,
  ``nodes.base``); a node whose scenario holds another value for a scenario key it was given all the
  same (a node-specific section of the planner's parameter file) is refused in one line naming both
  values and the fix (:func:`refuse_ignored`);
- ``qos_overrides.*``: rclpy declares those itself when a publisher or subscription is created with
  QoS overriding options, after the node's parameters.

Nodes that share one process and its arguments (the planner hosts the whole graph) are checked
together (:func:`together`): a name is unknown when none of the nodes it was given to declares it,
so ``planner --ros-args -p step_timeout:=5.0`` is the planner's setting, not an error of the other
nodes.
"""
from __future__ import annotations

import json
import math
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from avr_nodes.core.params import ParameterError, did_you_mean
from avr_nodes.core.scenario import FILE_KEYS, Scenario, is_file_reference

if TYPE_CHECKING:
    from rclpy.node import Node

__all__ = ["given_names", "declared_names", "refuse_unknown", "refuse_ignored", "scenario_overrides",
           "together", "unknown_message"]

#: rclpy's own parameters (declared by every Node), not listed among a node's parameters in messages
RCLPY_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})
#: override names rclpy itself declares later (QoS overriding options), never refused
RCLPY_PREFIXES = ("qos_overrides.",)

_GROUP: ContextVar[list[Node] | None] = ContextVar("avr_override_group", default=None)


def scenario_keys() -> frozenset[str]:
    """The scenario schema's keys (a scenario file's ``/**`` section, which every node receives)."""
    return frozenset(f.name for f in fields(Scenario) if f.name != "name")


def given_names(node: Node) -> set[str]:
    """The names of the parameter overrides that apply to ``node``: ``-p``, parameter files, the constructor's."""
    # rclpy 7.1.6 has no public accessor for them: Node.__init__ merges the context's and the node's arguments
    # (rcl's parameter overrides) and the constructor's ``parameter_overrides`` into the protected dict
    # ``Node._parameter_overrides``, which declare_parameter reads. Only its keys are read here, never changed.
    overrides = getattr(node, "_parameter_overrides", None)
    return set(overrides) if isinstance(overrides, dict) else set()


def declared_names(node: Node) -> set[str]:
    """Every parameter ``node`` has declared (rclpy's own included)."""
    return set(node.list_parameters([], 0).names)  # no prefix, depth 0: every name


def _allowed(name: str, keys: frozenset[str]) -> bool:
    return name in keys or name.startswith(RCLPY_PREFIXES)


def unknown_message(unknown: dict[str, set[str]], nodes: Sequence[Node]) -> str:
    """One line: which names ``nodes`` received but none of the receivers declares, each with its closest
    declared name (``unknown``: name -> the names the receivers declare)."""
    names = [n.get_name() for n in nodes]
    parts = []
    for name in sorted(unknown):
        parts.append(f"'{name}'{did_you_mean(name, unknown[name] | scenario_keys())}")
    what = "unknown parameter" + ("s " if len(parts) > 1 else " ") + ", ".join(parts)
    if len(nodes) == 1:
        own = sorted(declared_names(nodes[0]) - RCLPY_PARAMETERS)
        return (f"{names[0]}: {what}: not declared by {names[0]}, rclpy would ignore it; its parameters: "
                f"{', '.join(own)} (and a parameter file's /** section may hold the scenario's keys)")
    return f"{what}, given to {', '.join(names)}: none of them declares it, rclpy would ignore it"


def check(nodes: Sequence[Node]) -> None:
    """Raise ParameterError (one line) when some name given to ``nodes`` is declared by none of the nodes it
    was given to and is no scenario key."""
    keys = scenario_keys()
    declared = {id(n): declared_names(n) for n in nodes}
    receivers: dict[str, list[Node]] = {}
    for n in nodes:
        for name in given_names(n):
            receivers.setdefault(name, []).append(n)
    unknown: dict[str, set[str]] = {}
    for name, got in receivers.items():
        if _allowed(name, keys) or any(name in declared[id(n)] for n in got):
            continue
        unknown[name] = set().union(*(declared[id(n)] for n in got)) - RCLPY_PARAMETERS
    if unknown:
        shown = [n for n in nodes if any(n in receivers[name] for name in unknown)]
        raise ParameterError(unknown_message(unknown, shown))
    for n in nodes:
        refuse_ignored(n)


def refuse_unknown(node: Node) -> None:
    """Check ``node``'s overrides against what it declared (inside :func:`together`: at the block's end)."""
    group = _GROUP.get()
    if group is not None:
        group.append(node)
        return
    check([node])


@contextmanager
def together() -> Iterator[list[Node]]:
    """Nodes created inside share their arguments (one process): their overrides are checked when the block
    ends, a name against every node it was given to. Yields the nodes checked so far."""
    group: list[Node] = []
    token = _GROUP.set(group)
    try:
        yield group
    finally:
        _GROUP.reset(token)
    check(group)


def given_value(node: Node, name: str) -> Any:
    """The value of the override ``name`` given to ``node`` (lists as lists)."""
    overrides = getattr(node, "_parameter_overrides", None) or {}  # see given_names
    value: Any = getattr(overrides.get(name), "value", None)  # a ParameterValue's content, or None
    listed = isinstance(value, (tuple, list)) or type(value).__name__ == "array"
    return list(value) if listed else value


def given_scenario_values(node: Node) -> dict[str, Any]:
    """The scenario keys given to ``node`` that it does not declare, with their values (a relative
    file path resolved against the working directory): what a node that loads its own scenario
    applies to it."""
    out = {}
    for name in sorted(given_names(node) & scenario_keys() - declared_names(node)):
        value = given_value(node, name)
        if name in FILE_KEYS and isinstance(value, str) and value and is_file_reference(value):
            value = str(Path(value).resolve())
        out[name] = value
    return out


def _same(given: Any, ours: Any) -> bool:
    """Does a parameter's value equal the scenario's (numbers by value, a file by its path's last
    parts)?"""
    if isinstance(given, (list, tuple)) and isinstance(ours, (list, tuple)):
        return len(given) == len(ours) and all(_same(g, o) for g, o in zip(given, ours))
    numbers = isinstance(given, (int, float)) and isinstance(ours, (int, float))
    if numbers and not isinstance(given, bool):
        return math.isclose(float(given), float(ours), rel_tol=1e-9, abs_tol=1e-12)
    if isinstance(given, str) and isinstance(ours, str) and given != ours and given and ours:
        # a relative path given, resolved in ours
        g, o = Path(os.path.normpath(given)).parts, Path(ours).parts
        return not os.path.isabs(given) and len(g) <= len(o) and o[-len(g):] == g
    return bool(given == ours)


def refuse_ignored(node: Node) -> None:
    """Raise ParameterError (one line) when ``node`` was given a scenario key (``-p t_max:=1``, a
    parameter file) that it does not declare and whose value differs from the scenario it runs:
    rclpy would take it and the node would ignore it. A node without a loaded scenario
    (``parts.scenario_params`` empty) is not checked."""
    parts = getattr(node, "parts", None)
    ours = getattr(parts, "scenario_params", None)
    if not ours:
        return
    defaults = {f.name: f.default for f in fields(Scenario)}
    declared = declared_names(node)
    differ = []
    for name in sorted(given_names(node) & scenario_keys() - declared):
        given, runs = given_value(node, name), ours.get(name, defaults.get(name))
        if not _same(given, runs):
            shown = json.dumps(given, default=str)
            differ.append(f"{name}:={shown} (it runs {json.dumps(runs, default=str)})")
    if differ:
        who, scenario = node.get_name(), getattr(parts, "scenario", "") or "?"
        raise ParameterError(
            f"{who}: scenario key(s) {', '.join(differ)} given as parameters differ from its scenario "
            f"{scenario}, which it would run regardless; give them to every node (planner -p KEY:=VALUE, "
            "a --params-file's /** section) or put them in a scenario file and start the node with "
            "-p scenario:=FILE")


def ros_parameters(args: Sequence[str]) -> dict[str, str]:
    """Every ``-p name:=value`` (``-p <node>:name:=value``, ``--param``) after a ``--ros-args`` in
    ``args``: name -> its last value, unparsed."""
    out: dict[str, str] = {}
    in_ros, take = False, False
    for a in args:
        if a == "--ros-args":
            in_ros = True
        elif a == "--":
            in_ros = False
        elif in_ros and a in ("-p", "--param"):
            take = True
            continue
        elif take and ":=" in a:
            key, _, v = a.partition(":=")
            out[key.split(":")[-1]] = v
        take = False
    return out


def scenario_overrides(args: Sequence[str],
                       params_file: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """The scenario keys that the planner's command line gives as node parameters, to apply to its
    scenario: the ``/**`` section's keys of ``params_file`` (a relative file path in it relative to
    the file), then every ``-p KEY:=VALUE`` (read as YAML, as rclpy reads it; a relative file path
    relative to the working directory). ValueError naming the file when the parameter file cannot be
    read."""
    keys, out = scenario_keys(), {}
    if params_file is not None:
        try:
            data = yaml.safe_load(Path(params_file).read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise ValueError(f"--params-file {params_file}: cannot be read as YAML: {exc}") \
                from None
        section = data.get("/**", {}) if isinstance(data, dict) else {}
        values = section.get("ros__parameters", {}) if isinstance(section, dict) else {}
        for k, v in (values.items() if isinstance(values, dict) else ()):
            if k in keys:
                relative = k in FILE_KEYS and isinstance(v, str) and v and is_file_reference(v)
                near = relative and not os.path.isabs(v)
                out[k] = str((Path(params_file).parent / v).resolve()) if near else v
    for k, raw in ros_parameters(args).items():
        if k in keys:
            v = yaml.safe_load(raw)
            relative = k in FILE_KEYS and isinstance(v, str) and v and is_file_reference(v)
            out[k] = str(Path(v).resolve()) if relative else v
    return out


def ros_argument(args: Sequence[str], name: str) -> str | None:
    """The value of the last ``-p name:=value`` (or ``-p <node>:name:=value``, ``--param``) in
    ``args`` after a ``--ros-args``; None when there is none. For a setting a command needs before
    ROS starts (the planner loads its scenario first), so that ``-p scenario:=figures`` is read, not
    silently overridden."""
    return ros_parameters(args).get(name)
