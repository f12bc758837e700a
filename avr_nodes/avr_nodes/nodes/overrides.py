"""Refusing parameter names that no node declares.

rclpy ignores an override (``-p name:=value``, a ``--params-file`` section that applies to the node, the
constructor's ``parameter_overrides``) of a parameter the node never declares: a misspelt
``-p step_timout:=5.0`` used to run with the default timeout and no word. :func:`refuse_unknown` (called by
``nodes.common.declare`` once a node has declared its parameters) raises a one-line
:class:`~avr_nodes.core.params.ParameterError` naming each such name and the closest declared one.

Two kinds of names are not unknown although the node does not declare them:

- the scenario schema's keys (``core.scenario``): a scenario file is a parameter file whose ``/**`` section
  applies to every node (``--params-file cups.yaml``), and rclpy does not tell which section or argument
  an override came from, so they are allowed wherever they are given;
- ``qos_overrides.*``: rclpy declares those itself when a publisher or subscription is created with QoS
  overriding options, after the node's parameters.

Nodes that share one process and its arguments (the planner hosts the whole graph) are checked together
(:func:`together`): a name is unknown when none of the nodes it was given to declares it, so
``planner --ros-args -p step_timeout:=5.0`` is the planner's setting, not an error of the other nodes.
"""
from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import fields
from typing import TYPE_CHECKING

from avr_nodes.core.params import ParameterError, did_you_mean

if TYPE_CHECKING:
    from rclpy.node import Node

__all__ = ["given_names", "declared_names", "refuse_unknown", "together", "unknown_message"]

#: rclpy's own parameters (declared by every Node), not listed among a node's parameters in messages
RCLPY_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})
#: override names rclpy itself declares later (QoS overriding options), never refused
RCLPY_PREFIXES = ("qos_overrides.",)

_GROUP: ContextVar[list[Node] | None] = ContextVar("avr_override_group", default=None)


def scenario_keys() -> frozenset[str]:
    """The scenario schema's keys (a scenario file's ``/**`` section, which every node receives)."""
    from avr_nodes.core.scenario import Scenario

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


def ros_argument(args: Sequence[str], name: str) -> str | None:
    """The value of the last ``-p name:=value`` (or ``-p <node>:name:=value``, ``--param``) in ``args`` after a
    ``--ros-args``; None when there is none. For a setting a command needs before ROS starts (the planner loads
    its scenario first), so that ``-p scenario:=figures`` is read, not silently overridden."""
    value, in_ros, take = None, False, False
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
            if key.split(":")[-1] == name:
                value = v
        take = False
    return value
