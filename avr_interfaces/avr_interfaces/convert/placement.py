"""``sim/placed``: a simulator's acknowledgement that it placed the object of one episode (JSON in std_msgs/String).

A placer (avr_sim's stand-in ``robot``) answers each placement request on ``avr/sim/place`` (the reset request the
``viewpoint_driver`` forwards) with a :class:`Placement` carrying the request's header: that class now stands in
the cell, turned by ``yaw_deg`` about the workcell z axis (on a turntable: the object's yaw relative to the
turntable's angle). The planner scores an evaluation episode of the robot layout only when the reset stamp of the
episode was acknowledged with the episode's class. Encoded and decoded with the payloads' one encoder and reader
(``payloads.dump``, ``payloads.Fields``); errors are ConversionErrors naming the field.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from std_msgs.msg import Header, String

from ..payloads import Fields, dump
from .checks import ConversionError
from .stamps import header_to_dict

__all__ = ["Placement"]


@dataclass
class Placement:
    """``object`` placed, turned by ``yaw_deg`` (degrees about the workcell z axis), for the reset of ``header``."""

    object: str
    yaw_deg: float = 0.0
    header: Header = field(default_factory=Header)

    def to_msg(self) -> String:
        if not isinstance(self.object, str) or not self.object:
            raise ConversionError("object", f"a placement needs the class name, got {self.object!r}")
        yaw = self.yaw_deg
        if isinstance(yaw, bool) or not isinstance(yaw, int | float) or not math.isfinite(float(yaw)):
            raise ConversionError("yaw_deg", f"must be a finite number of degrees, got {yaw!r}")
        return dump({"header": header_to_dict(self.header), "object": self.object, "yaw_deg": float(yaw)})

    @classmethod
    def from_msg(cls, msg: String) -> Placement:
        d = Fields.load(msg, "placement")
        obj = d.get("object", str)
        if not obj:
            raise ConversionError("object", "placement 'object' must be a non-empty class name")
        return cls(obj, d.number("yaw_deg"), d.header())
