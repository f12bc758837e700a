"""The JSON payloads of the graph, carried in ``std_msgs/String``: one dataclass per topic, both directions.

``sim/reset`` (:class:`ResetRequest`), ``sim/status`` (:class:`Status`), ``termination`` (:class:`Verdict`),
``decision`` (:class:`Decision`), ``episode`` (:class:`EpisodeStart`), ``errors`` (:class:`NodeError`) and
``node_info`` (:class:`NodeInfo`).
Every payload is a JSON object with a ``header`` (``{"stamp": {"sec", "nanosec"}, "frame_id"}``, see
:func:`~avr_interfaces.convert.stamps.header_to_dict`). :func:`dump` is the one encoder, :meth:`Fields.load`
the one decoder and :meth:`Fields.get` the one field reader; ``to_msg`` validates a payload on the way out,
``from_msg`` on the way in, and both raise :class:`ConversionError` naming the field.
"""
from __future__ import annotations

import enum
import json
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal, TypeVar, cast, overload

import numpy as np
from std_msgs.msg import Header, String

from .convert.checks import WEIGHT_SUM_TOLERANCE, ConversionError, finite, pose_components
from .convert.stamps import Stamped, header_from_dict, header_to_dict, stamp_to_ns

T = TypeVar("T")
D = TypeVar("D")

#: the longest JSON payload a node reads (characters); the graph's payloads are well under 10 000
MAX_PAYLOAD_CHARS = 1_000_000


class _Required(enum.Enum):
    REQUIRED = enum.auto()


REQUIRED: Literal[_Required.REQUIRED] = _Required.REQUIRED
"""The default of a field that must be present (and not null)."""


def dump(d: dict[str, Any]) -> String:
    """A payload as std_msgs/String: sorted-key JSON without NaN or inf."""
    try:
        return String(data=json.dumps(d, allow_nan=False, sort_keys=True))
    except ValueError as err:
        raise ConversionError("data", f"cannot encode as JSON (NaN or inf?): {err}") from None


@dataclass(frozen=True)
class Fields:
    """The decoded JSON object of one payload; every error names the field and the payload ``kind``."""

    data: dict[str, Any]
    kind: str

    @classmethod
    def load(cls, msg: String, kind: str) -> Fields:
        """The JSON object in ``msg.data`` (anything else, or no JSON, is a ConversionError on 'data')."""
        if isinstance(msg.data, str) and len(msg.data) > MAX_PAYLOAD_CHARS:
            raise ConversionError("data", f"{kind} is {len(msg.data)} characters long: at most {MAX_PAYLOAD_CHARS}")
        try:
            d = json.loads(msg.data)
        except (ValueError, TypeError) as err:  # JSONDecodeError, an integer of too many digits
            raise ConversionError("data", f"{kind} must be a JSON object: {str(err)[:200]}") from None
        except RecursionError:  # nesting deeper than the interpreter's recursion limit
            raise ConversionError("data", f"{kind} must be a JSON object: nested too deeply") from None
        if not isinstance(d, dict):
            raise ConversionError("data", f"{kind} must be a JSON object, got {type(d).__name__}")
        return cls(d, kind)

    def __contains__(self, key: str) -> bool:
        return key in self.data

    @overload
    def get(self, key: str, types: type[T] | tuple[type[T], ...]) -> T: ...

    @overload
    def get(self, key: str, types: type[T] | tuple[type[T], ...], default: D) -> T | D: ...

    def get(self, key: str, types: type[T] | tuple[type[T], ...], default: object = REQUIRED) -> object:
        """The value of ``key`` if it is of ``types`` (a bool is no number); ``default`` when absent or null."""
        if key not in self.data or self.data[key] is None:
            if default is REQUIRED:
                raise ConversionError(key, f"{self.kind} needs '{key}'")
            return default
        v = self.data[key]
        allowed = types if isinstance(types, tuple) else (types,)
        if (isinstance(v, bool) and bool not in allowed) or not isinstance(v, allowed):
            raise ConversionError(key, f"{self.kind} '{key}' has the wrong type: got {v!r}")
        return v

    @overload
    def number(self, key: str) -> float: ...

    @overload
    def number(self, key: str, default: D) -> float | D: ...

    def number(self, key: str, default: object = REQUIRED) -> object:
        """A finite number (int or float, not bool) as float."""
        got = self.get(key, (int, float), default)
        if got is None or got is default:
            return got
        v = cast(float, got)
        if not math.isfinite(v):
            raise ConversionError(key, f"{self.kind} '{key}' must be finite, got {v}")
        return float(v)

    @overload
    def pose(self, key: str) -> np.ndarray: ...

    @overload
    def pose(self, key: str, default: D) -> np.ndarray | D: ...

    def pose(self, key: str, default: object = REQUIRED) -> object:
        """A list of 1 or 2 finite numbers (degrees) as a float64 array."""
        got = self.get(key, list, default)
        if got is default:
            return got
        v = cast(list[Any], got)
        if len(v) not in (1, 2) or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            raise ConversionError(key, f"{self.kind} '{key}' must be a list of 1 or 2 numbers (degrees), got {v!r}")
        return finite(np.asarray(v, dtype=np.float64), key)

    def header(self) -> Header:
        """The payload's header (required)."""
        return header_from_dict(self.get("header", dict))

    def optional_header(self) -> Header:
        """The payload's header if the key is there (then it must be valid), an empty Header otherwise."""
        return header_from_dict(self.data["header"]) if "header" in self.data else Header()


def stamp_of(msg: Stamped | String) -> int:
    """The capture stamp (ns) of any graph message: its ``header``, or the JSON ``header`` of a std_msgs/String.

    A message without either (e.g. class_probabilities) is a ConversionError on 'header'.
    """
    if isinstance(msg, String):
        d = Fields.load(msg, "message")
        if "header" not in d:
            raise ConversionError("header", "JSON message has no header")
        return stamp_to_ns(header_from_dict(d.data["header"]))
    header = getattr(msg, "header", None)
    if not isinstance(header, Header):
        raise ConversionError("header", f"{type(msg).__name__} carries no std_msgs/Header")
    return stamp_to_ns(header)


@dataclass
class ResetRequest:
    """``sim/reset``: put ``object`` at ``pose_deg``; answered by an image with ``header``'s stamp.

    ``image_readers`` (0: not said): how many subscribers of ``avr/image`` the sender sees. The image of an
    episode's first capture is sent once these are matched (``avr_sim.sim_node``): a reader the new simulator has
    not matched yet would miss it (volatile), and the episode would stall at its first view.

    ``object_yaw_deg`` (None: not said, the message as without it): a placement's yaw of the object about the
    workcell z axis, degrees, chosen by the ``viewpoint_driver`` for an arm without a turntable (the cell view it
    reaches minus the requested object-frame azimuth); a placer turns the object by it."""

    object: str
    pose_deg: np.ndarray
    seed: int | None = None
    header: Header = field(default_factory=Header)
    image_readers: int = 0
    object_yaw_deg: float | None = None

    def to_msg(self) -> String:
        if not isinstance(self.object, str) or not self.object:
            raise ConversionError("object", f"reset request needs an object (class) name, got {self.object!r}")
        pose = pose_components(self.pose_deg, "pose_deg", "1 or 2 components (degrees)")
        if self.seed is not None and (not isinstance(self.seed, (int, np.integer)) or self.seed < 0):
            raise ConversionError("seed", f"must be a non-negative int or None, got {self.seed!r}")
        if not isinstance(self.image_readers, (int, np.integer)) or self.image_readers < 0:
            raise ConversionError("image_readers", f"must be a non-negative int, got {self.image_readers!r}")
        yaw = self.object_yaw_deg
        if yaw is not None and (isinstance(yaw, bool) or not isinstance(yaw, (int, float, np.number))
                                or not math.isfinite(float(yaw))):
            raise ConversionError("object_yaw_deg", f"must be a finite number of degrees or None, got {yaw!r}")
        return dump({"header": header_to_dict(self.header), "object": self.object, "pose_deg": pose.tolist(),
                     "seed": None if self.seed is None else int(self.seed),
                     **({"image_readers": int(self.image_readers)} if self.image_readers else {}),
                     **({"object_yaw_deg": float(yaw)} if yaw is not None else {})})

    @classmethod
    def from_msg(cls, msg: String) -> ResetRequest:
        d = Fields.load(msg, "reset request")
        obj = d.get("object", str)
        if not obj:
            raise ConversionError("object", "reset request 'object' must be a non-empty class name")
        seed = d.get("seed", int, None)
        if seed is not None and seed < 0:
            raise ConversionError("seed", f"must be non-negative, got {seed}")
        header = d.optional_header()
        readers = d.get("image_readers", int, 0)
        if readers < 0:
            raise ConversionError("image_readers", f"must be non-negative, got {readers}")
        return cls(obj, d.pose("pose_deg"), seed, header, readers, d.number("object_yaw_deg", None))


@dataclass
class Status:
    """``sim/status``: ``level`` 'info' or 'error', a message saying what happened / what to do."""

    level: str
    message: str
    header: Header = field(default_factory=Header)
    extra: dict[str, Any] = field(default_factory=dict)

    LEVELS: ClassVar[tuple[str, ...]] = ("info", "error")
    _OWN: ClassVar[tuple[str, ...]] = ("header", "level", "message")

    def to_msg(self) -> String:
        if self.level not in self.LEVELS:
            raise ConversionError("level", f"must be one of {self.LEVELS}, got {self.level!r}")
        clash = set(self._OWN) & set(self.extra)
        if clash:
            raise ConversionError("extra", f"must not redefine {sorted(clash)}")
        return dump({"header": header_to_dict(self.header), "level": self.level, "message": str(self.message),
                     **self.extra})

    @classmethod
    def from_msg(cls, msg: String) -> Status:
        d = Fields.load(msg, "status")
        level = d.get("level", str)
        if level not in cls.LEVELS:
            raise ConversionError("level", f"must be one of {cls.LEVELS}, got {level!r}")
        header = d.optional_header()
        extra = {k: v for k, v in d.data.items() if k not in cls._OWN}
        return cls(level, d.get("message", str), header, extra)


@dataclass
class Verdict:
    """``termination``: the termination check of one belief."""

    done: bool
    reason: str  # 'certainty', 't_max' or '' (not done)
    class_name: str
    class_index: int
    certainty: float
    t: int  # views fused so far (1 after the first image)
    header: Header = field(default_factory=Header)

    REASONS: ClassVar[tuple[str, ...]] = ("certainty", "t_max", "")

    def to_msg(self) -> String:
        if self.reason not in self.REASONS or (self.reason == "") == bool(self.done):
            raise ConversionError("reason", f"must be 'certainty' or 't_max' when done and '' otherwise, got "
                                            f"done={self.done} reason={self.reason!r}")
        if not 0.0 <= float(self.certainty) <= 1.0 + WEIGHT_SUM_TOLERANCE:
            raise ConversionError("certainty", f"must lie in [0, 1], got {self.certainty}")
        if int(self.t) < 1 or int(self.class_index) < 0:
            raise ConversionError("t/class_index", f"t (views fused) must be >= 1 and class_index >= 0, got t={self.t} "
                                                   f"class_index={self.class_index}")
        return dump({"header": header_to_dict(self.header), "done": bool(self.done), "reason": self.reason,
                     "class": self.class_name, "class_index": int(self.class_index),
                     "certainty": float(self.certainty), "t": int(self.t)})

    @classmethod
    def from_msg(cls, msg: String) -> Verdict:
        d = Fields.load(msg, "termination verdict")
        v = cls(d.get("done", bool), d.get("reason", str), d.get("class", str), d.get("class_index", int),
                d.number("certainty"), d.get("t", int), d.header())
        v.to_msg()  # the same validation as on the way out
        return v


@dataclass
class TravelReport:
    """``travel``: the joint-space travel (rad: sum over the arm's joints and the turntable of ``|delta q|``) and the
    duration (s, at the arm's velocity limits) of the move that produced the capture with ``header``'s stamp; 0
    and 0 for an episode's first capture (``core.travel``)."""

    joint_rad: float
    duration_s: float
    header: Header = field(default_factory=Header)

    def to_msg(self) -> String:
        for name, v in (("joint_rad", self.joint_rad), ("duration_s", self.duration_s)):
            if not (math.isfinite(float(v)) and float(v) >= 0.0):
                raise ConversionError(name, f"must be a finite number >= 0, got {v}")
        return dump({"header": header_to_dict(self.header), "joint_rad": float(self.joint_rad),
                     "duration_s": float(self.duration_s)})

    @classmethod
    def from_msg(cls, msg: String) -> TravelReport:
        d = Fields.load(msg, "travel")
        t = cls(d.number("joint_rad"), d.number("duration_s"), d.header())
        t.to_msg()  # the same validation as on the way out
        return t


@dataclass
class Decision:
    """``decision``: the result of one episode."""

    episode: int
    class_name: str
    class_index: int
    certainty: float
    views: int
    reason: str
    pose_deg: np.ndarray | None = None
    true_class: str | None = None
    pose_error_deg: float | None = None
    header: Header = field(default_factory=Header)

    def to_msg(self) -> String:
        if self.reason not in ("certainty", "t_max"):
            raise ConversionError("reason", f"must be 'certainty' or 't_max', got {self.reason!r}")
        if int(self.views) < 1:
            raise ConversionError("views", f"must be >= 1, got {self.views}")
        pose = None if self.pose_deg is None else finite(np.asarray(self.pose_deg, dtype=np.float64).reshape(-1), "pose_deg").tolist()
        err = None if self.pose_error_deg is None else float(self.pose_error_deg)
        return dump({"header": header_to_dict(self.header), "episode": int(self.episode), "class": self.class_name,
                     "class_index": int(self.class_index), "certainty": float(self.certainty), "views": int(self.views),
                     "reason": self.reason, "pose_deg": pose, "true_class": self.true_class, "pose_error_deg": err})

    @classmethod
    def from_msg(cls, msg: String) -> Decision:
        d = Fields.load(msg, "decision")
        out = cls(d.get("episode", int), d.get("class", str), d.get("class_index", int), d.number("certainty"),
                  d.get("views", int), d.get("reason", str), d.pose("pose_deg", None), d.get("true_class", str, None),
                  d.number("pose_error_deg", None), d.header())
        out.to_msg()
        return out


def _fingerprints(value: object, key: str, kind: str) -> dict[str, str]:
    """A JSON object of node role -> fingerprint (non-empty strings), else a ConversionError on ``key``."""
    if not isinstance(value, dict) or not all(isinstance(k, str) and isinstance(v, str) and k and v
                                              for k, v in value.items()):
        raise ConversionError(key, f"{kind} '{key}' must map node roles to fingerprints (non-empty strings), "
                                   f"got {value!r}")
    return dict(value)


@dataclass
class EpisodeStart:
    """``episode``: an episode begins; its stamp is the first capture's.

    ``scenario`` and ``fingerprints`` (node role -> the fingerprint of the settings the planner expects that
    node to run with, :class:`NodeInfo`) say what the planner runs; a node whose own fingerprint differs refuses
    the episode. Both are left out of the JSON when empty (an episode start of an older planner or bag)."""

    episode: int
    seed: int
    mode: str  # 'train' or 'recognize'
    header: Header = field(default_factory=Header)
    scenario: str = ""
    fingerprints: dict[str, str] = field(default_factory=dict)

    MODES: ClassVar[tuple[str, ...]] = ("train", "recognize")

    def to_msg(self) -> String:
        if self.mode not in self.MODES:
            raise ConversionError("mode", f"must be one of {self.MODES}, got {self.mode!r}")
        if int(self.seed) < 0 or int(self.episode) < 0:
            raise ConversionError("seed/episode", f"must be non-negative, got seed={self.seed} episode={self.episode}")
        d: dict[str, Any] = {"header": header_to_dict(self.header), "episode": int(self.episode),
                             "seed": int(self.seed), "mode": self.mode}
        if self.scenario:
            d["scenario"] = str(self.scenario)
        if self.fingerprints:
            d["fingerprints"] = _fingerprints(self.fingerprints, "fingerprints", "episode start")
        return dump(d)

    @classmethod
    def from_msg(cls, msg: String) -> EpisodeStart:
        d = Fields.load(msg, "episode start")
        prints = d.get("fingerprints", dict, {})
        out = cls(d.get("episode", int), d.get("seed", int), d.get("mode", str), d.header(), d.get("scenario", str, ""),
                  _fingerprints(prints, "fingerprints", "episode start"))
        out.to_msg()
        return out


@dataclass
class NodeError:
    """``errors``: node ``node`` could not process the message with ``header``'s stamp."""

    node: str
    message: str
    header: Header = field(default_factory=Header)

    def to_msg(self) -> String:
        return dump({"header": header_to_dict(self.header), "node": str(self.node), "message": str(self.message)})

    @classmethod
    def from_msg(cls, msg: String) -> NodeError:
        d = Fields.load(msg, "node error")
        return cls(d.get("node", str), d.get("message", str), d.header())


@dataclass
class NodeInfo:
    """``node_info``: what node ``node`` (of ``role``: simulator, feature_extractor, belief_fusion,
    viewpoint_policy, termination) runs with, announced once at start-up on a latched topic.

    ``scenario``: the scenario name ('' for the simulator, which takes render settings, not a scenario);
    ``settings``: the scenario settings the node uses (JSON), ``fingerprint`` a hash of them (equal settings,
    equal fingerprint); ``parameters``: the node's own parameters that are no scenario setting (e.g. the policy),
    for the log and the bag, not compared."""

    node: str
    role: str
    scenario: str
    fingerprint: str
    settings: dict[str, Any]
    parameters: dict[str, Any] = field(default_factory=dict)
    header: Header = field(default_factory=Header)

    def to_msg(self) -> String:
        for key in ("node", "role", "fingerprint"):
            value = getattr(self, key)
            if not isinstance(value, str) or not value:
                raise ConversionError(key, f"node info needs a non-empty '{key}', got {value!r}")
        if not isinstance(self.scenario, str):
            raise ConversionError("scenario", f"node info 'scenario' must be a string, got {self.scenario!r}")
        for key in ("settings", "parameters"):
            if not isinstance(getattr(self, key), dict):
                raise ConversionError(key, f"node info '{key}' must be a JSON object, got {getattr(self, key)!r}")
        return dump({"header": header_to_dict(self.header), "node": self.node, "role": self.role,
                     "scenario": self.scenario, "fingerprint": self.fingerprint, "settings": self.settings,
                     "parameters": self.parameters})

    #: the longest announcement a reader takes (characters): a node's settings are a few kilobytes; a longer one
    #: is refused before it is parsed, so every reader of ``node_info`` keeps at most this much per announcement
    MAX_CHARS: ClassVar[int] = 65_536

    @classmethod
    def from_msg(cls, msg: String) -> NodeInfo:
        if isinstance(msg.data, str) and len(msg.data) > cls.MAX_CHARS:
            raise ConversionError("data", f"node info is {len(msg.data)} characters long: at most {cls.MAX_CHARS} "
                                          f"(a node's settings are a few kilobytes)")
        d = Fields.load(msg, "node info")
        out = cls(d.get("node", str), d.get("role", str), d.get("scenario", str, ""), d.get("fingerprint", str),
                  d.get("settings", dict), d.get("parameters", dict, {}), d.optional_header())
        out.to_msg()
        return out
