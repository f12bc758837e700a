"""The belief (particle set, the RL state of Eq. 18) <-> ``sensor_msgs/PointCloud2``.

Beliefs go in as any :class:`BeliefLike` (``avr_nodes.core.types.Belief`` qualifies; this package does not
import ``avr_nodes``) and come out as :class:`BeliefData`, from which a node builds the core ``Belief``
with its ``PoseSpace``.
"""
from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField

from .. import frames
from .checks import ConversionError, check_precision, finite, require_classes, sums_to_one
from .stamps import StampLike, as_header

CLASS_SHELL_STEP = 0.5  # belief cloud: class k is drawn on the view sphere of radius 1 + 0.5 k
EXACT_DEGREE_TOLERANCE_RAD = 1e-6

_PF = {np.dtype("<f4"): PointField.FLOAT32, np.dtype("<f8"): PointField.FLOAT64}
_PF_DTYPE = {PointField.FLOAT32: "<f4", PointField.FLOAT64: "<f8"}
_XYZ = ("x", "y", "z")
_EXACT_FIELDS = ("azimuth_deg", "elevation_deg")


class BeliefLike(Protocol):
    """A particle set: class names, class index per particle, poses in degrees ``(M, D)``, weights summing to 1."""

    @property
    def class_names(self) -> Sequence[str]: ...

    @property
    def classes(self) -> np.ndarray: ...

    @property
    def poses(self) -> np.ndarray: ...

    @property
    def weights(self) -> np.ndarray: ...


@dataclass
class BeliefData:
    """A particle set as it travels: class indices, poses in degrees ``(M, D)``, weights summing to 1."""

    class_names: tuple[str, ...]
    classes: np.ndarray
    poses: np.ndarray
    weights: np.ndarray

    @property
    def dims(self) -> int:
        return int(self.poses.shape[1])

    @property
    def size(self) -> int:
        return int(self.classes.shape[0])


def _belief_fields(dims: int) -> tuple[str, ...]:
    return (*_XYZ, "class", "azimuth", "elevation", "weight") if dims == 2 else (*_XYZ, "class", "azimuth", "weight")


def _check_belief_values(names: tuple[str, ...], classes: np.ndarray, poses: np.ndarray, weights: np.ndarray) -> None:
    require_classes(names)
    finite(poses, "poses")
    finite(weights, "weights")
    integral = classes.dtype.kind in "iu" or not (classes != np.round(classes)).any()  # integer arrays are integral
    if not integral or classes.min() < 0 or classes.max() >= len(names):
        raise ConversionError("class", f"must be integer indices in [0, {len(names)}) for classes {list(names)}, "
                                       f"got values in [{classes.min()}, {classes.max()}]")
    if (weights < 0).any():
        raise ConversionError("weight", "must be non-negative")
    sums_to_one(weights, "weight")


def _layout(dims: int, precision: str) -> tuple[tuple[str, ...], np.dtype, tuple[tuple[str, int, int], ...]]:
    """The belief cloud's point layout for ``dims`` and ``precision`` (computed once each): field names, the
    record dtype and (name, offset, PointField datatype) per field."""
    key = (dims, precision)
    layout = _LAYOUTS.get(key)
    if layout is None:
        vdt = np.dtype("<f4" if precision == "float32" else "<f8")
        fields = _belief_fields(dims)
        if precision == "float64":
            fields = (*fields, *_EXACT_FIELDS[:dims])
        dtypes = [np.dtype("<f4")] * 4 + [vdt] * (len(fields) - 4)
        offsets = np.cumsum([0] + [dt.itemsize for dt in dtypes[:-1]])
        record = np.dtype({"names": list(fields), "formats": dtypes})
        layout = (fields, record, tuple((n, int(off), _PF[dt]) for n, dt, off in zip(fields, dtypes, offsets)))
        _LAYOUTS[key] = layout
    return layout


_LAYOUTS: dict[tuple[int, str], tuple[tuple[str, ...], np.dtype, tuple[tuple[str, int, int], ...]]] = {}


def belief_to_cloud(belief: BeliefLike, header: StampLike | None = None, precision: str = "float32") -> PointCloud2:
    """A belief (``class_names``, ``classes``, ``poses`` in degrees, ``weights``) as PointCloud2.

    Fields x, y, z (float32, for viewers: the viewpoint on the shell of radius 1 + 0.5 * class), class, azimuth,
    elevation (2-D only), weight (radians; ``precision`` 'float32' or 'float64'). ``width`` = particles, ``height`` 1.
    With 'float64' also ``azimuth_deg`` (and ``elevation_deg``): the core's degrees bit for bit, which the decoder
    prefers (a degrees -> radians -> degrees round trip changes about one value in ten by an ulp).
    """
    check_precision(precision)
    names = tuple(belief.class_names)
    classes = np.asarray(belief.classes)
    weights = np.asarray(belief.weights, dtype=np.float64).reshape(-1)
    m = classes.shape[0] if classes.ndim == 1 else -1
    if m <= 0:
        raise ConversionError("classes", f"must be a non-empty 1-D array, got shape {classes.shape}")
    poses = np.asarray(belief.poses, dtype=np.float64)
    if poses.ndim == 1:
        poses = poses.reshape(m, -1)
    if poses.shape not in ((m, 1), (m, 2)):
        raise ConversionError("poses", f"must have shape ({m}, 1) or ({m}, 2), got {poses.shape}")
    if weights.shape != (m,):
        raise ConversionError("weights", f"must have shape ({m},), got {weights.shape}")
    _check_belief_values(names, classes, poses, weights)
    dims = poses.shape[1]
    _, record, spec = _layout(dims, precision)
    rec = np.zeros(m, dtype=record)
    az = np.radians(poses[:, 0])
    shell = 1.0 + CLASS_SHELL_STEP * classes
    if dims == 2:
        el = np.radians(poses[:, 1])
        ring = shell * np.cos(el)
        rec["z"] = shell * np.sin(el)
        rec["elevation"] = el
    else:  # elevation 0: cos 1, sin 0 (z stays 0), the same values as the general formula
        ring = shell
    rec["x"] = ring * np.cos(az)
    rec["y"] = ring * np.sin(az)
    rec["class"] = classes
    rec["azimuth"] = az
    rec["weight"] = weights
    if precision == "float64":  # the core's degrees bit for bit (a radian round trip is not exact)
        rec["azimuth_deg"] = poses[:, 0]
        if dims == 2:
            rec["elevation_deg"] = poses[:, 1]
    msg = PointCloud2()
    msg.header = as_header(header, frames.OBJECT)
    msg.height, msg.width = 1, m
    msg.fields = [PointField(name=n, offset=off, datatype=dt, count=1) for n, off, dt in spec]
    msg.is_bigendian = False
    msg.point_step = rec.dtype.itemsize
    msg.row_step = msg.point_step * m
    msg.is_dense = True
    msg.data = rec.tobytes()
    return msg


def _cloud_records(msg: PointCloud2, by_name: dict[str, PointField], required: tuple[str, ...]) -> np.ndarray:
    """The cloud's points as a record array of the ``required`` fields, after checking the layout."""
    if msg.is_bigendian:
        raise ConversionError("is_bigendian", "big-endian point clouds are not supported: publish little-endian")
    m = int(msg.width) * int(msg.height)
    if m <= 0:
        raise ConversionError("width", f"belief cloud has no points (width {msg.width}, height {msg.height})")
    point_step = int(msg.point_step)
    formats, offsets = [], []
    for n in required:
        f = by_name[n]
        if f.datatype not in _PF_DTYPE or f.count != 1:
            raise ConversionError(f"fields.{n}", f"must be one FLOAT32 or FLOAT64 value, got datatype {f.datatype} "
                                                 f"count {f.count}")
        size = 4 if f.datatype == PointField.FLOAT32 else 8
        if f.offset + size > point_step:
            raise ConversionError(f"fields.{n}", f"offset {f.offset} + {size} exceeds point_step {point_step}")
        formats.append(_PF_DTYPE[f.datatype])
        offsets.append(int(f.offset))
    if int(msg.row_step) != point_step * int(msg.width):
        raise ConversionError("row_step", f"must be point_step * width = {point_step * int(msg.width)}, got {msg.row_step}")
    data = _buffer(msg.data)
    if len(data) != int(msg.row_step) * int(msg.height):
        raise ConversionError("data", f"length {len(data)} != row_step * height = {int(msg.row_step) * int(msg.height)}")
    try:
        dt = _points_dtype(required, tuple(formats), tuple(offsets), point_step)
    except ValueError as err:
        raise ConversionError("fields", f"overlapping or invalid field offsets: {err}") from None
    return np.frombuffer(data, dtype=dt, count=m)


@functools.lru_cache(maxsize=32)  # a graph sends one or two layouts; bounded against clouds of every layout
def _points_dtype(names: tuple[str, ...], formats: tuple[str, ...], offsets: tuple[int, ...], itemsize: int) -> np.dtype:
    """The record dtype of the named fields at their offsets in points of ``itemsize`` bytes (ValueError if invalid)."""
    return np.dtype({"names": list(names), "formats": list(formats), "offsets": list(offsets), "itemsize": itemsize})


def _buffer(data: object) -> memoryview:
    """The message's bytes, without a copy where they support the buffer protocol (rclpy: array.array)."""
    try:
        return memoryview(data).cast("B")  # type: ignore[arg-type]
    except TypeError:
        return memoryview(bytes(data))  # type: ignore[call-overload]


def _exact_degrees(msg: PointCloud2, by_name: dict[str, PointField], exact: list[str], poses_rad: np.ndarray) -> np.ndarray:
    """The poses from the float64 degree fields, checked against the radian fields."""
    dims = poses_rad.shape[1]
    if len(exact) != dims or any(by_name[n].datatype != PointField.FLOAT64 or by_name[n].count != 1 for n in exact):
        raise ConversionError("fields", f"exact degree fields must be {list(_EXACT_FIELDS[:dims])}, one FLOAT64 "
                                        f"value each, got {exact}")
    for n in exact:
        if by_name[n].offset + 8 > int(msg.point_step):
            raise ConversionError(f"fields.{n}", f"offset {by_name[n].offset} + 8 exceeds point_step {msg.point_step}")
    dt_deg = _points_dtype(tuple(exact), ("<f8",) * dims, tuple(int(by_name[n].offset) for n in exact),
                           int(msg.point_step))
    deg = np.frombuffer(_buffer(msg.data), dtype=dt_deg, count=poses_rad.shape[0])
    poses = np.empty(poses_rad.shape)
    for i, n in enumerate(exact):
        poses[:, i] = deg[n]
    finite(poses, "azimuth_deg/elevation_deg")
    rad = np.radians(poses)
    if not (rad == poses_rad).all():  # what the encoder sends agrees exactly; anything else within the tolerance
        off = np.abs(np.mod(rad - poses_rad + np.pi, 2.0 * np.pi) - np.pi)  # wrapped difference
        if (off > EXACT_DEGREE_TOLERANCE_RAD).any():
            raise ConversionError("azimuth_deg", "the exact degree fields disagree with azimuth/elevation "
                                                 f"(up to {float(off.max()):.3g} rad)")
    return poses


def cloud_to_belief(msg: PointCloud2, class_names: Sequence[str]) -> BeliefData:
    """A belief PointCloud2 as :class:`BeliefData` (poses in degrees, azimuth in [0, 360), weights renormalised).

    ``class_names`` come from the scenario (or the class_probabilities topic): the cloud carries indices only.

    The decode is a function of the message's layout, bytes and ``class_names`` alone, so the last successful one
    is remembered: the same cloud delivered to several subscribers of one process (termination, viewpoint_policy
    and the planner of the in-process graph) is checked and converted once, each caller gets its own arrays.
    """
    names = tuple(class_names)
    key = (names, int(msg.height), int(msg.width), int(msg.point_step), int(msg.row_step), bool(msg.is_bigendian),
           tuple((f.name, int(f.offset), int(f.datatype), int(f.count)) for f in msg.fields))
    data = np.frombuffer(_buffer(msg.data), dtype=np.uint8)
    last = _last_decoded
    if last is not None and last[0] == key and last[1].shape == data.shape and (last[1] == data).all():
        return _copied(last[2])
    belief = _decode_cloud(msg, names)
    _remember(key, data.copy(), _copied(belief))
    return belief


def _copied(b: BeliefData) -> BeliefData:
    return BeliefData(b.class_names, b.classes.copy(), b.poses.copy(), b.weights.copy())


#: the last decoded cloud: (layout key, its bytes, its BeliefData); one cloud (~58 KB), replaced by the next
_last_decoded: tuple[tuple[object, ...], np.ndarray, BeliefData] | None = None


def _remember(key: tuple[object, ...], data: np.ndarray, belief: BeliefData) -> None:
    global _last_decoded
    _last_decoded = (key, data, belief)  # one reference assignment: safe for concurrent executor threads


def _decode_cloud(msg: PointCloud2, names: tuple[str, ...]) -> BeliefData:
    """:func:`cloud_to_belief` without the memory: check the layout and values, convert."""
    by_name = {f.name: f for f in msg.fields}
    if len(by_name) != len(msg.fields):  # which of two same-named fields holds the values is anyone's guess
        names_sent = [f.name for f in msg.fields]
        raise ConversionError("fields", f"duplicate field name(s) {sorted({n for n in names_sent if names_sent.count(n) > 1})}"
                                        f": each field must appear once (have {names_sent})")
    dims = 2 if "elevation" in by_name else 1
    required = _belief_fields(dims)
    missing = [n for n in required if n not in by_name]
    if missing:
        raise ConversionError("fields", f"belief cloud lacks field(s) {missing}; expected {list(required)} "
                                        f"(have {[f.name for f in msg.fields]})")
    rec = _cloud_records(msg, by_name, required)
    classes_f = rec["class"].astype(np.float64)
    finite(classes_f, "class")
    poses_rad = np.empty((classes_f.shape[0], dims))  # one copy out of the message's buffer
    poses_rad[:, 0] = rec["azimuth"]
    if dims == 2:
        poses_rad[:, 1] = rec["elevation"]
    finite(poses_rad, "azimuth/elevation")
    weights = rec["weight"].astype(np.float64)
    finite(weights, "weight")
    exact = [n for n in _EXACT_FIELDS[:dims] if n in by_name]
    poses = _exact_degrees(msg, by_name, exact, poses_rad) if exact else np.degrees(poses_rad)
    poses[:, 0] = np.mod(poses[:, 0], 360.0)
    poses[poses[:, 0] >= 360.0, 0] = 0.0  # a tiny negative azimuth rounds up to 360.0
    _check_belief_values(names, classes_f, poses, weights)
    total = float(weights.sum())
    if abs(total - 1.0) > 1e-12:  # float32 storage: renormalise; exact float64 weights stay as they are
        weights = weights / total
    return BeliefData(names, classes_f.astype(np.int64), poses, weights)
