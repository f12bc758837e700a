"""Stamps: ``builtin_interfaces/Time`` and ``std_msgs/Header`` <-> integer nanoseconds, and headers as JSON dicts.

Every message of a capture carries the capture's stamp (see :mod:`avr_interfaces.topics`); the core and
the nodes handle it as integer nanoseconds.
"""
from __future__ import annotations

from typing import Any, Literal, Protocol, TypeAlias

import numpy as np
from builtin_interfaces.msg import Time
from std_msgs.msg import Header

from .checks import ConversionError

NS_PER_S = 1_000_000_000
MAX_SEC = 2**31 - 1  # builtin_interfaces/Time.sec is an int32

StampLike: TypeAlias = Time | Header | int
"""What a stamp can be given as: a ``Time``, a ``Header`` (its stamp) or integer nanoseconds."""


class Stamped(Protocol):
    """Any message with a ``std_msgs/Header`` (Image, PointCloud2, PoseStamped, Vector3Stamped, JointState)."""

    @property
    def header(self) -> Header: ...


def stamp_to_ns(stamp: StampLike) -> int:
    """A stamp (``builtin_interfaces/Time``, a ``Header`` or integer nanoseconds) as integer nanoseconds."""
    if isinstance(stamp, Header):
        stamp = stamp.stamp
    if isinstance(stamp, (int, np.integer)):
        if stamp < 0:
            raise ConversionError("header.stamp", f"must be non-negative, got {int(stamp)} ns")
        return int(stamp)
    if isinstance(stamp, Time):
        return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)
    raise ConversionError("header.stamp", f"expected builtin_interfaces/Time or int nanoseconds, got {type(stamp).__name__}")


#: CDR encapsulation identifiers (the first two bytes of a serialized message): byte order of what follows
_CDR_BYTE_ORDER: dict[bytes, Literal["big", "little"]] = {b"\x00\x00": "big", b"\x00\x01": "little"}


def serialized_stamp_ns(data: bytes) -> int:
    """The header stamp (ns) of a serialized (CDR) message that starts with a ``std_msgs/Header`` (Image,
    PointCloud2, PoseStamped, ...), read from its first 12 bytes without deserializing it: a subscriber that
    needs only the stamp (``raw=True``) skips building the message.

    Layout: 2 bytes encapsulation id (CDR big or little endian), 2 bytes options, then the header's
    ``builtin_interfaces/Time``: int32 sec, uint32 nanosec. Anything else is a ConversionError.
    """
    buf = bytes(data[:12])
    order = _CDR_BYTE_ORDER.get(buf[:2])
    if order is None or len(buf) < 12:
        raise ConversionError("header.stamp", f"not a plain CDR message with a header (first bytes {buf.hex()})")
    sec = int.from_bytes(buf[4:8], order, signed=True)
    nanosec = int.from_bytes(buf[8:12], order)
    if sec < 0 or nanosec >= NS_PER_S:
        raise ConversionError("header.stamp", f"sec must be >= 0 and nanosec < 1e9, got sec {sec}, nanosec {nanosec}")
    return sec * NS_PER_S + nanosec


def ns_to_stamp(ns: int) -> Time:
    """Integer nanoseconds as ``builtin_interfaces/Time``."""
    ns = stamp_to_ns(ns)
    if ns // NS_PER_S > MAX_SEC:
        raise ConversionError("header.stamp", f"{ns} ns is beyond builtin_interfaces/Time (sec <= {MAX_SEC})")
    return Time(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def make_header(stamp: StampLike, frame_id: str = "") -> Header:
    """A header with the capture's stamp and the given frame."""
    return Header(stamp=ns_to_stamp(stamp_to_ns(stamp)), frame_id=frame_id)


def as_header(header: StampLike | None, frame_id: str) -> Header:
    """The header a message is sent with: ``header`` itself, or a stamp (default 0) in ``frame_id``."""
    if header is None:
        return make_header(0, frame_id)
    if isinstance(header, Header):
        return header
    return make_header(header, frame_id)


def header_to_dict(header: Header) -> dict[str, Any]:
    """The JSON form of a header: ``{"stamp": {"sec", "nanosec"}, "frame_id"}``."""
    return {"stamp": {"sec": int(header.stamp.sec), "nanosec": int(header.stamp.nanosec)},
            "frame_id": str(header.frame_id)}


def header_from_dict(d: object, field: str = "header") -> Header:
    """A header from its JSON form (any decoded JSON value; anything else than that form is refused)."""
    if not isinstance(d, dict) or not isinstance(d.get("stamp"), dict):
        raise ConversionError(field, 'expected {"stamp": {"sec": int, "nanosec": int}, "frame_id": str}')
    sec, nanosec = d["stamp"].get("sec"), d["stamp"].get("nanosec")
    if not (isinstance(sec, int) and isinstance(nanosec, int)) or isinstance(sec, bool) or isinstance(nanosec, bool) \
            or not 0 <= sec <= MAX_SEC or not 0 <= nanosec < NS_PER_S:
        raise ConversionError(f"{field}.stamp", f"sec must be an int in [0, {MAX_SEC}] and nanosec an int in [0, 1e9), "
                                                f"got {d['stamp']}")
    frame_id = d.get("frame_id", "")
    if not isinstance(frame_id, str):
        raise ConversionError(f"{field}.frame_id", f"must be a string, got {frame_id!r}")
    return Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id)
