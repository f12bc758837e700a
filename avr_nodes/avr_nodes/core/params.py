"""Parameters as data: one ranged, typed specification for every setting a user gives.

A :class:`Param` names a setting, its default (which fixes its type), a description and what is allowed
(a closed range or a set of choices). ``check`` returns the value (ints given for floats become floats)
or raises :class:`ParameterError` naming the setting, the value and what is allowed. The scenario
schema, every node's ROS parameters and the simulator's are declared with it (the rclpy side, the
``ParameterDescriptor``, is ``avr_nodes.nodes.common.descriptor`` / ``declare``).
"""
from __future__ import annotations

import argparse
import difflib
import math
import re
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from typing import NoReturn

__all__ = ["CommandParser", "ParamValue", "Param", "ParameterError", "did_you_mean"]

#: the value types a parameter can have (as ROS 2 parameters can: scalars and lists of them)
ParamValue = bool | int | float | str | list


class ParameterError(ValueError):
    """A parameter is missing, of the wrong type or outside its allowed range."""


@dataclass(frozen=True)
class Param:
    """A parameter: default, description and the allowed values (range or choices)."""

    name: str
    default: ParamValue
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[ParamValue, ...] | None = None
    dynamic: bool = False
    """A list parameter that also takes a single number (a one-element list), as a scenario file gives one
    motion sigma; as a ROS parameter it is declared with dynamic typing."""

    def allowed(self) -> str:
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.lo is not None or self.hi is not None:
            lo = "-inf" if self.lo is None else self.lo
            hi = "inf" if self.hi is None else self.hi
            return f"in [{lo}, {hi}]"
        return f"of type {type(self.default).__name__}"

    def check(self, value: object, owner: str) -> ParamValue:
        """``value`` if it is allowed (an int given for a float parameter becomes a float), else
        ParameterError naming ``owner``, the parameter and what it must be."""
        where = f"{owner}: parameter '{self.name}'"
        expected = type(self.default)
        if expected is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if expected is list:
            if self.dynamic and _is_number(value):
                value = [value]
            if not isinstance(value, (list, tuple)):
                raise ParameterError(f"{where} must be a list, got {value!r}")
            value = list(value)
            if isinstance(self.default, list) and self.default and all(isinstance(v, float) for v in self.default):
                if not value or not all(_is_number(v) for v in value):  # a list of floats: of numbers, as floats
                    raise ParameterError(f"{where} must be a non-empty list of numbers, got {value!r}")
                value = [float(v) for v in value]
        elif not isinstance(value, expected) or (expected is not bool and isinstance(value, bool)):
            raise ParameterError(f"{where} must be {expected.__name__}, got {value!r} ({type(value).__name__})")
        if self.choices is not None and value not in self.choices:
            raise ParameterError(f"{where} = {value!r} is not allowed: use {self.allowed()}")
        values = value if isinstance(value, list) else [value]
        for v in values:
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                if isinstance(v, float) and not math.isfinite(v):
                    raise ParameterError(f"{where} = {value!r} must be finite")
                if (self.lo is not None and v < self.lo) or (self.hi is not None and v > self.hi):
                    raise ParameterError(f"{where} = {value!r} is outside the allowed range: must be {self.allowed()}")
        return value  # type: ignore[return-value]  # checked above to be of the default's type


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` with the known name closest to a misspelt ``name`` (difflib), or ``""``."""
    close = difflib.get_close_matches(name, sorted(known), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


#: argparse's message for a value outside an option's choices: the value and the quoted choices
_INVALID_CHOICE = re.compile(r"invalid choice: '?(?P<value>[^' ]*)'? \(choose from (?P<choices>.*)\)")


class CommandParser(argparse.ArgumentParser):
    """The argument parser of every avr command: a usage error is one line, ``PROG: what was wrong (did you mean
    'x'?) (see PROG --help)``, exit status 2; an unknown option or choice names the closest known one."""

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: {message}{self.suggestion(message)} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)

    def suggestion(self, message: str) -> str:
        """The "did you mean" of a usage error: the known option closest to the first unknown one, or the
        choice closest to a value outside the choices; ``""`` when nothing is close."""
        if message.startswith("unrecognized arguments:"):
            known = [o for o in self._option_string_actions if o.startswith("--")]
            for arg in message.removeprefix("unrecognized arguments:").split():
                if arg.startswith("--"):
                    hint = did_you_mean(arg.split("=", 1)[0], known)
                    if hint:
                        return hint
            return ""
        match = _INVALID_CHOICE.search(message)
        if match is None:
            return ""
        choices = [c.strip().strip("'\"") for c in match.group("choices").split(",")]
        return did_you_mean(match.group("value"), choices)
