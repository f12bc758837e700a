"""Every policy by name: the built-in specs and the plug-ins found by entry point (docs/plugins.md).

A :class:`PolicySpec` is a policy's name, its settings class (a frozen dataclass, or None when the policy
takes plain keywords), its build function ``PolicyParts -> Policy`` and what it needs: an experience base, an
observation model, a travel estimate. Selection is a lookup (:func:`policy_spec`); the experiment and the nodes
ask a spec what to prepare (:func:`needs_experience`) instead of comparing names.

Plug-ins: an installed distribution's entry point in group ``avr.policies`` (``ENTRY_POINT_GROUP``) whose name
is the policy's name and whose object is a callable taking one :class:`PolicyParts` and returning a ``Policy``.
Its optional attribute ``needs_experience = True`` asks for an experience base (trained for it like rl's). The
entry points are read at each call (``importlib.metadata`` over ``sys.path``), so a package put on the path is
seen without a restart; a plug-in module is imported only when its policy is built or asked what it needs. A
plug-in may not take a built-in's name, two plug-ins not one name, and one that cannot be imported is named with
its package (:class:`PolicyPluginError`, one line). Nothing here imports rclpy.
"""
from __future__ import annotations

import argparse
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from ..experience import ExperienceBase
from ..params import ParamValue
from ..protocols import PredictiveObservationModel
from ..types import PoseSpace
from .base import Policy, TravelEstimate
from .info_gain import InformationGainPolicy
from .info_gain_cost import InformationGainCostPolicy
from .kernel_q import KernelQConfig, KernelQPolicy
from .lookahead import LookaheadConfig, LookaheadPolicy
from .random import RandomPolicy

__all__ = ["BUILTIN_SPECS", "ENTRY_POINT_GROUP", "POLICY_NAMES", "PolicyParts", "PolicyPluginError", "PolicySpec",
           "build_policy", "needs_experience", "plugin_names", "policy_arg", "policy_names", "policy_spec"]

#: the entry point group of policy plug-ins
ENTRY_POINT_GROUP = "avr.policies"


class PolicyPluginError(ValueError):
    """A policy plug-in that cannot be used (a taken name, an import error, not a callable); one line."""


@dataclass(frozen=True)
class PolicyParts:
    """What a policy is built from: the one argument of a spec's build function and of a plug-in's callable.

    ``observation_model``: the scenario's likelihood (``observe``, ``log_likelihood``, ``expected_features``;
    None where no model is at hand, e.g. ``make_policy("random")``). ``experience()``: the scenario's experience
    base, loaded or trained when first called (ValueError when there is none). ``travel``: the expected joint
    travel of moves (``(pose, moves) -> rad``) when the scenario has an arm, with ``travel_cost_per_rad`` (the
    scenario's lambda, 0 without an arm). ``space`` and ``class_names``: the pose space and the classes (None and
    empty when not given). ``scenario``: its name; ``settings``: its parameters (``Scenario.to_params``);
    ``seed``: its seed. ``knobs``: the keyword settings given for this policy (the scenario's for the built-ins,
    a caller's overrides). ``name``: the policy being built.
    """

    name: str
    observation_model: PredictiveObservationModel | None = None
    load_experience: Callable[[], ExperienceBase] | None = None
    travel: TravelEstimate | None = None
    travel_cost_per_rad: float = 0.0
    space: PoseSpace | None = None
    class_names: tuple[str, ...] = ()
    scenario: str = ""
    settings: Mapping[str, ParamValue] = field(default_factory=dict)
    seed: int = 0
    knobs: Mapping[str, Any] = field(default_factory=dict)

    def experience(self) -> ExperienceBase:
        """The experience base (loaded or trained now, on first use); ValueError when none can be had."""
        if self.load_experience is None:
            raise ValueError(f"policy {self.name!r} needs an experience base (train one first)")
        return self.load_experience()


@dataclass(frozen=True)
class PolicySpec:
    """A policy: its name, settings class (frozen dataclass; None: plain keywords), build function and needs.

    ``needs_observation_model`` / ``needs_travel``: refused without them (``build_policy``);
    ``prices_travel``: given the scenario's travel estimate when it has an arm; ``plugin``: found by entry point
    (``origin``: its ``module:object`` and package)."""

    name: str
    build: Callable[[PolicyParts], Policy]
    settings: type | None = None
    needs_experience: bool = False
    needs_observation_model: bool = False
    needs_travel: bool = False
    prices_travel: bool = False
    plugin: bool = False
    origin: str = ""


def _observation_model(parts: PolicyParts) -> PredictiveObservationModel:
    if parts.observation_model is None:  # build_policy checks it first
        raise ValueError(f"policy {parts.name!r} needs an observation model")
    return parts.observation_model


def _build_rl(parts: PolicyParts) -> Policy:
    return KernelQPolicy(parts.experience(), KernelQConfig.from_knobs(**parts.knobs), parts.travel,
                         parts.travel_cost_per_rad)


def _build_info_gain_cost(parts: PolicyParts) -> Policy:
    if parts.travel is None:  # build_policy checks it first
        raise ValueError(f"policy {parts.name!r} needs a travel estimate")
    return InformationGainCostPolicy(_observation_model(parts), parts.travel, parts.travel_cost_per_rad,
                                     **parts.knobs)


def _build_lookahead(parts: PolicyParts) -> Policy:
    return LookaheadPolicy(_observation_model(parts), parts.travel, parts.travel_cost_per_rad,
                           LookaheadConfig.from_knobs(**parts.knobs))


#: the built-in policies, in the order they are listed
BUILTIN_SPECS: Mapping[str, PolicySpec] = {s.name: s for s in (
    PolicySpec("rl", _build_rl, KernelQConfig, needs_experience=True, prices_travel=True),
    PolicySpec("random", lambda parts: RandomPolicy()),
    PolicySpec("info_gain", lambda parts: InformationGainPolicy(_observation_model(parts), **parts.knobs),
               needs_observation_model=True),
    PolicySpec("info_gain_cost", _build_info_gain_cost, needs_observation_model=True, needs_travel=True,
               prices_travel=True),
    PolicySpec("lookahead", _build_lookahead, LookaheadConfig, needs_observation_model=True, prices_travel=True),
)}
#: the built-in policies' names
POLICY_NAMES = tuple(BUILTIN_SPECS)


def _origin(ep: EntryPoint) -> str:
    dist = ep.dist.name if ep.dist is not None else "an unknown package"
    return f"{ep.value} from {dist}"


def _plugin_entry_points() -> dict[str, EntryPoint]:
    """The entry points of group ``avr.policies`` on ``sys.path`` now, by name; PolicyPluginError for a name that
    is a built-in's or two plug-ins'."""
    out: dict[str, EntryPoint] = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in BUILTIN_SPECS:
            raise PolicyPluginError(
                f"policy plug-in {ep.name!r} ({_origin(ep)}) takes the name of a built-in policy; rename its "
                f"entry point in group {ENTRY_POINT_GROUP} (built-in: {', '.join(POLICY_NAMES)})")
        if ep.name in out and out[ep.name].value != ep.value:
            raise PolicyPluginError(
                f"two policy plug-ins are named {ep.name!r} ({_origin(out[ep.name])}; {_origin(ep)}); uninstall one "
                f"or rename its entry point in group {ENTRY_POINT_GROUP}")
        out.setdefault(ep.name, ep)
    return out


def plugin_names() -> tuple[str, ...]:
    """The installed plug-ins' policy names, sorted (their modules are not imported)."""
    return tuple(sorted(_plugin_entry_points()))


def policy_names() -> tuple[str, ...]:
    """Every policy name: the built-ins, then the installed plug-ins' (sorted)."""
    return POLICY_NAMES + plugin_names()


def policy_arg(text: str) -> str:
    """A command's ``--policy NAME`` (``type=`` of argparse): a built-in name at once, else an installed plug-in's
    (the entry points read only then). An unknown name is argparse's "invalid choice" (so the avr parsers add the
    closest name), a broken plug-in its one line."""
    if text in POLICY_NAMES:
        return text
    try:
        known = policy_names()
    except PolicyPluginError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    if text not in known:
        raise argparse.ArgumentTypeError(f"invalid choice: {text!r} (choose from {', '.join(map(repr, known))})")
    return text


def _plugin_spec(ep: EntryPoint) -> PolicySpec:
    try:
        obj = ep.load()
    except Exception as exc:  # whatever the plug-in's import raises: one line naming it
        detail = str(exc).splitlines()[0] if str(exc) else ""
        raise PolicyPluginError(
            f"policy plug-in {ep.name!r} ({_origin(ep)}) cannot be loaded: {type(exc).__name__}: {detail}; fix "
            "or uninstall that package") from None
    if not callable(obj):
        raise PolicyPluginError(f"policy plug-in {ep.name!r} ({_origin(ep)}) is a {type(obj).__name__}, not a "
                                "callable taking the policy parts; point the entry point at a function or class")
    return PolicySpec(ep.name, obj, needs_experience=bool(getattr(obj, "needs_experience", False)),
                      prices_travel=True, plugin=True, origin=_origin(ep))


def policy_spec(name: str) -> PolicySpec:
    """The spec of policy ``name``: a built-in, else an installed plug-in (imported now); ValueError naming the
    known policies, PolicyPluginError for a plug-in that cannot be used."""
    if name in BUILTIN_SPECS:
        return BUILTIN_SPECS[name]
    plugins = _plugin_entry_points()
    if name not in plugins:
        raise ValueError(f"unknown policy {name!r}; known: {', '.join(POLICY_NAMES + tuple(sorted(plugins)))}")
    return _plugin_spec(plugins[name])


def needs_experience(name: str) -> bool:
    """Whether policy ``name`` is built from an experience base (rl; a plug-in that says so)."""
    return policy_spec(name).needs_experience


def build_policy(spec: PolicySpec, parts: PolicyParts) -> Policy:
    """The policy of ``spec`` from ``parts``: ValueError when a part it needs is missing; a plug-in's result must
    be a ``Policy`` (``name`` and ``select(belief, rng, allowed=None)``)."""
    name = spec.name
    if spec.needs_travel and (parts.observation_model is None or parts.travel is None):
        raise ValueError(f"policy {name!r} needs an observation model and a travel estimate (a scenario with an "
                         "arm, e.g. arm: panda_turntable)")
    if spec.needs_observation_model and parts.observation_model is None:
        raise ValueError(f"policy {name!r} needs an observation model")
    if spec.needs_experience and parts.load_experience is None:
        raise ValueError(f"policy {name!r} needs an experience base (train one first)")
    policy = spec.build(parts)
    if spec.plugin and not isinstance(policy, Policy):
        raise PolicyPluginError(f"policy plug-in {name!r} ({spec.origin}) returned a {type(policy).__name__}, not "
                                "a Policy (a 'name' and select(belief, rng, allowed=None))")
    return policy
