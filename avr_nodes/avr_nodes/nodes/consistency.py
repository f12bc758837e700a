"""Scenario consistency of the graph: what each node announces it runs with, and the planner's comparison.

Every node publishes one :class:`~avr_interfaces.payloads.NodeInfo` at start-up on the latched
``avr/node_info``: its role, scenario, the settings it uses (``Components.node_settings``; the simulator: its
render and motion settings) and their :func:`fingerprint`. The planner compares them with its own scenario
(:class:`GraphCheck`) and refuses to start an episode while they differ, or while one node name is announced with
different settings (a conflict); its episode start carries the fingerprints it expects, so a node that joins later
with other settings refuses the episode itself. What the planner keeps of the announcements, and when it forgets
them: ``nodes.announcements``.
"""
from __future__ import annotations

import hashlib
import json
import math
import shlex
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes import simulation
from avr_nodes.core.scenario import scenario_file

from .announcements import Announcements
from .common import MAX_ECHO, clip
from .components import NODE_ROLES

if TYPE_CHECKING:
    from rclpy.node import Node

#: the recognition nodes' roles (``Components.node_settings``)
ROLES = NODE_ROLES
SIMULATOR = "simulator"
#: simulator settings not compared: every reset request reseeds the simulator's noise
UNCOMPARED_SIMULATOR_SETTINGS = frozenset({"seed"})


def fingerprint(settings: Mapping[str, Any]) -> str:
    """A short hash of ``settings`` (canonical JSON): equal settings, equal fingerprint."""
    text = json.dumps(settings, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def flatten(settings: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested settings as one level, keys joined with dots (``experience.t_max``)."""
    out: dict[str, Any] = {}
    for key, value in settings.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def _number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def same(a: object, b: object) -> bool:
    """Equal settings: numbers within 1e-9 (relative), lists element by element (a one-element list stands for
    the same value on every axis, as the simulator's ``motion_sigma_deg``), anything else ``==``."""
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b) and 1 in (len(a), len(b)):
            a, b = (list(a) * len(b), b) if len(a) == 1 else (a, list(b) * len(a))
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, bool) != isinstance(b, bool):
        return False
    if _number(a) and _number(b):
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)  # type: ignore[arg-type]
    return a == b


def differences(expected: Mapping[str, Any], announced: Mapping[str, Any],
                keys: Iterable[str] | None = None) -> list[str]:
    """``name: ours <planner's value> / theirs <announced value>`` for every differing setting (``keys``: only
    these; default every key of either side, nested keys flattened)."""
    want, have = flatten(expected), flatten(announced)
    names = sorted(set(want) | set(have)) if keys is None else list(keys)
    missing = "<not set>"
    return [f"{k}: ours {_value(want.get(k, missing))} / theirs {_value(have.get(k, missing))}"
            for k in names if not same(want.get(k, missing), have.get(k, missing))]


#: characters of one setting's value in a mismatch line, and settings named per node (a class list,
#: an experience configuration: a refusal stays short)
MAX_VALUE = 60
MAX_DIFFERENCES = 6


def _value(v: object) -> str:
    text = json.dumps(v, default=str)
    return text if len(text) <= MAX_VALUE else f"{text[:MAX_VALUE - 3]}..."


def _shorten(diffs: list[str]) -> list[str]:
    more = len(diffs) - MAX_DIFFERENCES
    return diffs if more <= 0 else [*diffs[:MAX_DIFFERENCES], f"and {more} more setting(s)"]


def _package(role: str) -> str:
    """The package of the executable that runs ``role``: the simulator the simulation package's (the distribution
    that registers it, ``simulation.package``), the rest avr_nodes'."""
    if role != SIMULATOR:
        return "avr_nodes"
    return simulation.package() or "<simulation package>"


def planner_command(scenario: str, argv: Sequence[str] = ()) -> str:
    """The planner's command on ``scenario``: ``planner --scenario <scenario>`` with the planner options of ``argv``
    (its command line) but its scenario (``--scenario``, ``--params-file``) and its ``--ros-args`` (whose scenario
    keys would set the settings the other nodes do not run again), quoted for a shell."""
    words = ["planner", "--scenario", scenario]
    args = list(argv)
    if "--ros-args" in args:
        args = args[:args.index("--ros-args")]
    skip = False
    for arg in args:
        if skip:
            skip = False
            continue
        if arg in ("--scenario", "--params-file"):
            skip = True
            continue
        if not arg.startswith(("--scenario=", "--params-file=")):
            words.append(arg)
    return " ".join(shlex.quote(w) for w in words)


def refusal(node: str, ep: cv.EpisodeStart, scenario: str, own: str, role: str) -> str:
    """Why a node refuses an episode start whose fingerprint for its ``role`` is not its own ``own``."""
    return (f"refusing episode {ep.episode}: the planner runs scenario {clip(repr(ep.scenario))} and expects {role} "
            f"fingerprint {ep.fingerprints.get(role)}, this node runs scenario {scenario!r} with fingerprint {own}; "
            f"it does not take part. {how_to_start(ep.scenario if 0 < len(ep.scenario) <= MAX_ECHO else scenario)}")


def how_to_start(scenario: str, simulator_args: Iterable[str] = ()) -> str:
    """How to start the nodes with the settings of ``scenario`` (its parameter file)."""
    path = scenario_file(scenario) if scenario else "<scenario>.yaml"
    text = (f"Start every node alike: the recognition nodes with `--ros-args --params-file {path}` "
            f"(or `-p scenario:={scenario or '<scenario>'}`), the simulator with `--ros-args --params-file {path}`")
    args = list(simulator_args)
    return text + (f" (or `{' '.join(args)}`)." if args else ".")


class GraphCheck:
    """The planner's view of the announcements (:class:`~avr_nodes.nodes.announcements.Announcements`: checked,
    bounded, those of nodes in the graph), compared with the settings the planner's own components give each role
    (``expected``) and the simulator settings of its scenario (``simulator``; empty: no simulator settings to
    compare, e.g. a stand-in simulator). Two different announcements under one node name are a conflict."""

    def __init__(self, expected: Mapping[str, Mapping[str, Any]], simulator: Mapping[str, Any]) -> None:
        self.expected = {role: dict(s) for role, s in expected.items()}
        self.fingerprints = {role: fingerprint(s) for role, s in self.expected.items()}
        self.simulator = dict(simulator)
        self.announcements = Announcements(fingerprint, (SIMULATOR, *ROLES))
        #: the differing settings of each announcement (empty: it matches), worked out once: checked every episode
        self._lines: dict[tuple[str, str, str, str], list[str]] = {}

    def listen(self, node: Node, on_refused: Callable[[str], None] | None = None) -> None:
        """Subscribe ``node`` to ``avr/node_info`` (``on_refused``: one line per refused announcement); from then on
        only announcements of nodes that publish there count, and those of publishers that left are forgotten."""
        self.announcements.listen(node, on_refused)

    def add(self, info: cv.NodeInfo) -> None:
        """Keep an announcement as it is (the subscription checks what it receives before it keeps it)."""
        self.announcements.add(info)

    def present(self, nodes: Iterable[str] | None = None) -> list[cv.NodeInfo]:
        """The announcements of the nodes in ``nodes`` (the graph's node names now; None: every one that counts)."""
        self.announcements.refresh()
        return self.announcements.current(nodes)

    def silent(self, nodes: Iterable[str] | None = None) -> list[str]:
        """The roles none of whose nodes has announced its settings yet."""
        heard = {i.role for i in self.present(nodes)}
        roles = [*self.expected, *([SIMULATOR] if self.simulator else [])]
        return [r for r in roles if r not in heard]

    def mismatches(self, nodes: Iterable[str] | None = None) -> list[str]:
        """One line per differing setting of each node whose settings differ from the planner's (``node: setting:
        ours <value> / theirs <value>``, at most MAX_DIFFERENCES a node), and one per node name announced with
        different settings (a conflict)."""
        infos = self.present(nodes)
        keys = {_key(i) for i in infos}
        for key in [k for k in self._lines if k not in keys]:
            del self._lines[key]
        conflicts = self.announcements.conflicts(nodes)
        out = [f"{clip(info.node)}: {diff}" for info in infos if info.node not in conflicts
               for diff in self._diffs(info)]
        for name, group in sorted(conflicts.items()):
            each = "; ".join(f"{_who(info)}: {', '.join(self._diffs(info)) or 'as the planner expects'}"
                             for info in group)
            out.append(f"{clip(name)} is announced on '{topics.NODE_INFO.name}' with {len(group)} different settings, "
                       f"a conflict (another process announces itself as {clip(name)}: stop it, or run this graph on "
                       f"a ROS_DOMAIN_ID of its own): {each}")
        return out

    def fix(self, scenario: str, nodes: Iterable[str] | None = None, planner_argv: Sequence[str] = (),
            simulator_args: Sequence[str] = ()) -> str | None:
        """The one command that makes the graph alike, on the side most nodes agree on (None: nothing differs but
        conflicts, or nothing at all). When most announced nodes differ from the planner (``scenario``) and those
        that name a scenario all name the same other one: the planner's command on it (:func:`planner_command`,
        its options from ``planner_argv``); else the command that restarts the differing node(s) on the planner's
        scenario (the simulator with ``simulator_args``: its own ``-p`` arguments of the planner's scenario)."""
        conflicts = self.announcements.conflicts(nodes)
        infos = [i for i in self.present(nodes) if i.node not in conflicts]
        wrong = [i for i in infos if self._diffs(i)]
        if not wrong:
            return None
        named = {i.scenario for i in wrong if i.scenario}
        if 2 * len(wrong) > len(infos) and len(named) == 1 and scenario not in named:
            (theirs,) = named
            return (f"`{planner_command(clip(theirs), planner_argv)}` (most nodes, {len(wrong)} of {len(infos)}, "
                    f"agree on scenario {clip(repr(theirs))})")
        path = scenario_file(scenario) if scenario else None
        commands = []
        for info in wrong:
            if info.role == SIMULATOR and simulator_args:  # exactly the settings the planner expects
                tail = " ".join(a for a in simulator_args if a != "--ros-args")
            else:
                tail = f"--params-file {path if path is not None else '<scenario>.yaml'}"
            commands.append(f"`ros2 run {_package(info.role)} {info.role} --ros-args {tail}`")
        who = ", ".join(clip(i.node) for i in wrong)
        return f"restart {who} on the planner's scenario {clip(repr(scenario))}: {'; '.join(commands)}"

    def refusal(self, scenario: str, nodes: Iterable[str] | None = None, planner_argv: Sequence[str] = (),
                simulator_args: Sequence[str] = (), label: str = "") -> str | None:
        """The planner's refusal to start an episode (None: every node runs what it runs): a heading line, one
        indented line per differing setting (:meth:`mismatches`) and ``fix: <the one command>`` (:meth:`fix`)."""
        lines = self.mismatches(nodes)
        if not lines:
            return None
        text = (f"the graph's nodes do not run what the planner runs (scenario {clip(repr(label or scenario))}); "
                "no episode started:\n" + "\n".join(f"  {line}" for line in lines))
        fix = self.fix(scenario, nodes, planner_argv, simulator_args)
        return text if fix is None else f"{text}\nfix: {fix}"

    def _diffs(self, info: cv.NodeInfo) -> list[str]:
        key = _key(info)
        if key not in self._lines:
            self._lines[key] = self._mismatch(info)
        return self._lines[key]

    def _mismatch(self, info: cv.NodeInfo) -> list[str]:
        """``setting: ours <value> / theirs <value>`` for each setting of ``info`` that differs from the planner's
        (at most MAX_DIFFERENCES and a count of the rest); empty when none does."""
        if info.role == SIMULATOR:
            keys = [k for k in self.simulator if k not in UNCOMPARED_SIMULATOR_SETTINGS]
            diffs = differences(self.simulator, info.settings, keys)
        elif info.role in self.expected and info.fingerprint != self.fingerprints[info.role]:
            diffs = differences(self.expected[info.role], info.settings) or [
                f"fingerprint: ours {self.fingerprints[info.role]} / theirs {info.fingerprint}"]
        else:
            return []
        return _shorten(diffs)


def _key(info: cv.NodeInfo) -> tuple[str, str, str, str]:
    return (info.node, info.role, info.fingerprint, info.scenario)


def _who(info: cv.NodeInfo) -> str:
    return f"{clip(info.node)} (scenario {clip(repr(info.scenario))}, fingerprint {info.fingerprint})" \
        if info.scenario else f"{clip(info.node)} (fingerprint {info.fingerprint})"
