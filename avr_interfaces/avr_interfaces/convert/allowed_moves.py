"""``allowed_moves``: the moves whose target view the arm reaches, from the view of one capture (JSON in
std_msgs/String).

The capture's producer (the simulator with view limits, the ``viewpoint_driver`` of an arm without a turntable)
publishes an :class:`AllowedMoves` before the capture's image, with the capture's header; the ``viewpoint_policy``
node proposes a move of the set for the belief of that stamp. The fields are those of
``avr_nodes.core.views.MoveSet.to_dict`` (this package does not import the core). Encoded and decoded with the
payloads' one encoder and reader (``payloads.dump``, ``payloads.Fields``); errors are ConversionErrors naming the
field.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from std_msgs.msg import Header, String

from ..payloads import Fields, dump
from .checks import ConversionError
from .stamps import header_to_dict

__all__ = ["AllowedMoves"]


def _interval(value: object, key: str, kind: str, lo: float, hi: float) -> tuple[float, float]:
    """A ``[lo, hi]`` pair of finite numbers within ``[lo, hi]``, first <= second; ConversionError on ``key``."""
    bad = ConversionError(key, f"{kind} '{key}' needs [lo, hi] degrees with {lo:g} <= lo <= hi <= {hi:g}, got "
                               f"{value!r}")
    if not isinstance(value, (list, tuple)) or len(value) != 2 or not all(
            isinstance(v, (int, float, np.number)) and not isinstance(v, bool) and math.isfinite(float(v)) for v in value):
        raise bad
    a, b = float(value[0]), float(value[1])
    if not lo - 1e-9 <= a <= b <= hi + 1e-9:
        raise bad
    return a, b


@dataclass
class AllowedMoves:
    """``allowed_moves``: the relative moves whose target view the arm reaches, from the view of the capture with
    ``header``'s stamp (published before that capture's image): ``azimuth_deg`` intervals ``[lo, hi]`` inside
    [-180, 180] and, in 2-D, the d_elevation interval ``elevation_deg`` (None in 1-D), degrees. The fields of
    ``avr_nodes.core.views.MoveSet.to_dict`` (:meth:`from_dict`, :meth:`to_dict`)."""

    azimuth_deg: list[tuple[float, float]]
    elevation_deg: tuple[float, float] | None = None
    header: Header = field(default_factory=Header)

    def _checked(self) -> tuple[list[tuple[float, float]], tuple[float, float] | None]:
        if not isinstance(self.azimuth_deg, (list, tuple)) or not self.azimuth_deg:
            raise ConversionError("azimuth_deg", f"allowed moves need at least one [lo, hi] interval, got "
                                                 f"{self.azimuth_deg!r}")
        az = [_interval(p, "azimuth_deg", "allowed moves", -180.0, 180.0) for p in self.azimuth_deg]
        el = None if self.elevation_deg is None else _interval(self.elevation_deg, "elevation_deg", "allowed moves",
                                                               -90.0, 90.0)
        return az, el

    def to_dict(self) -> dict[str, Any]:
        """``{"azimuth_deg": [[lo, hi], ...], "elevation_deg": [lo, hi] | None}`` (validated)."""
        az, el = self._checked()
        return {"azimuth_deg": [list(p) for p in az], "elevation_deg": None if el is None else list(el)}

    @classmethod
    def from_dict(cls, d: dict[str, Any], header: Header | None = None) -> AllowedMoves:
        """From ``MoveSet.to_dict()``'s data and the capture's header."""
        if not isinstance(d, dict) or "azimuth_deg" not in d:
            raise ConversionError("azimuth_deg", f"allowed moves need 'azimuth_deg', got {d!r}")
        out = cls(list(d["azimuth_deg"]), d.get("elevation_deg"), header or Header())
        out._checked()
        return out

    def to_msg(self) -> String:
        return dump({"header": header_to_dict(self.header), **self.to_dict()})

    @classmethod
    def from_msg(cls, msg: String) -> AllowedMoves:
        d = Fields.load(msg, "allowed moves")
        el = d.get("elevation_deg", list, None)
        out = cls(d.get("azimuth_deg", list), None if el is None else _interval(el, "elevation_deg", "allowed moves",
                                                                                -90.0, 90.0), d.header())
        out.azimuth_deg, out.elevation_deg = out._checked()
        return out
