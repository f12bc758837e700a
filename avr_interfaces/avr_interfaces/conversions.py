"""Every conversion between avr core values and the standard messages of the graph, both directions.

The core speaks numpy and degrees; messages speak radians (REP 103). This module does not import
``avr_nodes``: beliefs go in as any object with ``class_names``, ``classes``, ``poses`` (degrees) and
``weights`` attributes (``avr_nodes.core.types.Belief`` qualifies) and come out as :class:`BeliefData`,
from which a node builds the core ``Belief`` with its ``PoseSpace``.

Every decoder validates what it reads and raises :class:`ConversionError` naming the message field
that is wrong and what was expected.
"""
from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from sensor_msgs.msg import Image, JointState, PointCloud2, PointField
from std_msgs.msg import Float32MultiArray, Header, MultiArrayDimension, String

from . import frames

__all__ = [
    "ConversionError", "BeliefData", "ResetRequest", "Status", "Verdict", "Decision", "EpisodeStart", "NodeError",
    "stamp_to_ns", "ns_to_stamp", "stamp_of", "make_header", "header_to_dict", "header_from_dict",
    "image_to_msg", "msg_to_image", "features_to_msg", "msg_to_features", "move_to_msg", "msg_to_move",
    "viewpoint_to_pose_msg", "pose_msg_to_viewpoint", "belief_to_cloud", "cloud_to_belief",
    "class_probabilities_to_msg", "msg_to_class_probabilities", "joint_state_to_msg", "msg_to_joint_state",
    "IMAGE_ENCODINGS", "FEATURE_ENCODINGS", "CLASS_LABEL_PREFIX",
]

NS_PER_S = 1_000_000_000
MAX_SEC = 2**31 - 1  # builtin_interfaces/Time.sec is an int32
IMAGE_ENCODINGS = ("mono8", "rgb8", "bgr8")
FEATURE_ENCODINGS = ("32FC1", "32FC2", "64FC1", "64FC2")
CLASS_LABEL_PREFIX = "class:"
WEIGHT_SUM_TOLERANCE = 1e-4
CLASS_SHELL_STEP = 0.5  # belief cloud: class k is drawn on the view sphere of radius 1 + 0.5 k


class ConversionError(ValueError):
    """A message (or a core value) cannot be converted; ``field`` names the offending field."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


# --------------------------------------------------------------------------------------------- stamps
def stamp_to_ns(stamp: Time | Header | int) -> int:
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


def ns_to_stamp(ns: int) -> Time:
    ns = stamp_to_ns(ns)
    if ns // NS_PER_S > MAX_SEC:
        raise ConversionError("header.stamp", f"{ns} ns is beyond builtin_interfaces/Time (sec <= {MAX_SEC})")
    return Time(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def make_header(stamp: Time | Header | int, frame_id: str = "") -> Header:
    """A header with the capture's stamp and the given frame."""
    return Header(stamp=ns_to_stamp(stamp_to_ns(stamp)), frame_id=frame_id)


def header_to_dict(header: Header) -> dict[str, Any]:
    return {"stamp": {"sec": int(header.stamp.sec), "nanosec": int(header.stamp.nanosec)},
            "frame_id": str(header.frame_id)}


def header_from_dict(d: Any, field: str = "header") -> Header:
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


def stamp_of(msg: Any) -> int:
    """The capture stamp (ns) of any graph message: its ``header``, or the JSON ``header`` of a std_msgs/String."""
    if isinstance(msg, String):
        d = _load_json(msg, "message")
        if "header" not in d:
            raise ConversionError("header", "JSON message has no header")
        return stamp_to_ns(header_from_dict(d["header"]))
    header = getattr(msg, "header", None)
    if not isinstance(header, Header):
        raise ConversionError("header", f"{type(msg).__name__} carries no std_msgs/Header")
    return stamp_to_ns(header)


def _as_header(header: Header | Time | int | None, frame_id: str) -> Header:
    if header is None:
        return make_header(0, frame_id)
    if isinstance(header, Header):
        return header
    return make_header(header, frame_id)


def _finite(values: np.ndarray, field: str) -> np.ndarray:
    if not np.all(np.isfinite(values)):
        raise ConversionError(field, f"must be finite (no NaN or inf), got {np.asarray(values).ravel()[:8].tolist()}")
    return values


# --------------------------------------------------------------------------------------------- images
def image_to_msg(image: np.ndarray, header: Header | Time | int | None = None, encoding: str | None = None) -> Image:
    """A core image (uint8 ``(H, W)`` mono or ``(H, W, 3)`` RGB) as sensor_msgs/Image.

    ``encoding`` defaults to mono8 / rgb8; ``bgr8`` reorders an RGB array's channels.
    """
    a = np.asarray(image)
    if a.dtype != np.uint8:
        raise ConversionError("image", f"must be a uint8 array, got dtype {a.dtype}")
    if a.ndim == 2:
        enc = encoding or "mono8"
        if enc != "mono8":
            raise ConversionError("encoding", f"a (H, W) image is mono8, cannot send it as '{enc}'")
    elif a.ndim == 3 and a.shape[2] == 3:
        enc = encoding or "rgb8"
        if enc not in ("rgb8", "bgr8"):
            raise ConversionError("encoding", f"an (H, W, 3) RGB image is sent as rgb8 or bgr8, not '{enc}'")
        if enc == "bgr8":
            a = a[:, :, ::-1]
    else:
        raise ConversionError("image", f"must have shape (H, W) or (H, W, 3), got {a.shape}")
    if a.shape[0] == 0 or a.shape[1] == 0:
        raise ConversionError("image", f"must not be empty, got shape {a.shape}")
    a = np.ascontiguousarray(a)
    msg = Image()
    msg.header = _as_header(header, frames.CAMERA_OPTICAL)
    msg.height, msg.width = int(a.shape[0]), int(a.shape[1])
    msg.encoding = enc
    msg.is_bigendian = 0
    msg.step = int(a.shape[1] * (1 if a.ndim == 2 else 3))
    msg.data = a.tobytes()
    return msg


def _checked_rows(msg: Image, bytes_per_pixel: int) -> np.ndarray:
    """The image data as a (height, width * bytes_per_pixel) uint8 array, row padding removed."""
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if h <= 0 or w <= 0:
        raise ConversionError("height/width", f"must be positive, got {h} x {w}")
    row = w * bytes_per_pixel
    if step < row:
        raise ConversionError("step", f"must be >= width * {bytes_per_pixel} = {row} bytes for '{msg.encoding}', got {step}")
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if data.size != step * h:
        raise ConversionError("data", f"length {data.size} != step * height = {step} * {h} = {step * h}")
    return data.reshape(h, step)[:, :row]


def msg_to_image(msg: Image) -> np.ndarray:
    """sensor_msgs/Image (mono8, rgb8, bgr8) as a core image: uint8 ``(H, W)`` or RGB ``(H, W, 3)``."""
    enc = str(msg.encoding)
    if enc not in IMAGE_ENCODINGS:
        raise ConversionError("encoding", f"unsupported image encoding '{enc}': use one of {', '.join(IMAGE_ENCODINGS)}")
    if enc == "mono8":
        return _checked_rows(msg, 1).copy()
    rgb = _checked_rows(msg, 3).reshape(int(msg.height), int(msg.width), 3)
    return np.ascontiguousarray(rgb[:, :, ::-1] if enc == "bgr8" else rgb)


# --------------------------------------------------------------------------------------------- features
def features_to_msg(features: np.ndarray, header: Header | Time | int | None = None,
                    precision: str = "float32") -> Image:
    """A feature array as sensor_msgs/Image: ``(N,)`` -> 1 x N 32FC1, ``(H, W)`` -> 32FC1, ``(H, W, 2)`` -> 32FC2.

    Pass the source image's header so the features carry its stamp and frame. ``precision='float64'``
    sends 64FC1 / 64FC2 instead (exact core values; the in-graph nodes use it).
    """
    if precision not in ("float32", "float64"):
        raise ConversionError("precision", f"must be 'float32' or 'float64', got {precision!r}")
    a = np.asarray(features)
    if not np.issubdtype(a.dtype, np.number) or np.iscomplexobj(a):
        raise ConversionError("features", f"must be a real numeric array, got dtype {a.dtype}")
    if a.ndim == 1:
        a = a.reshape(1, -1)
    if a.ndim == 2:
        channels = 1
    elif a.ndim == 3 and a.shape[2] == 2:
        channels = 2
    else:
        raise ConversionError("features", f"must have shape (N,), (H, W) or (H, W, 2), got {np.shape(features)}")
    if a.size == 0:
        raise ConversionError("features", "must not be empty")
    bits = 32 if precision == "float32" else 64
    values = np.ascontiguousarray(a, dtype=f"<f{bits // 8}")
    _finite(values, "features")
    msg = Image()
    msg.header = _as_header(header, frames.CAMERA_OPTICAL)
    msg.height, msg.width = int(values.shape[0]), int(values.shape[1])
    msg.encoding = f"{bits}FC{channels}"
    msg.is_bigendian = 0
    msg.step = int(values.shape[1] * (bits // 8) * channels)
    msg.data = values.tobytes()
    return msg


def msg_to_features(msg: Image, shape: Sequence[int] | None = None) -> np.ndarray:
    """A features image as ``(N,)`` (1 x N xxFC1), ``(H, W)`` (xxFC1) or ``(H, W, 2)`` (xxFC2), float32/64 as sent.

    ``shape``: the expected feature shape (e.g. ``(N,)`` for a PCA vector); the values are reshaped to it
    and a different count raises ConversionError.
    """
    enc = str(msg.encoding)
    if enc not in FEATURE_ENCODINGS:
        raise ConversionError("encoding", f"unsupported feature encoding '{enc}': use one of {', '.join(FEATURE_ENCODINGS)}")
    channels = 1 if enc.endswith("C1") else 2
    size = 4 if enc.startswith("32") else 8
    rows = _checked_rows(msg, size * channels)
    dtype = (">" if msg.is_bigendian else "<") + f"f{size}"
    values = np.ascontiguousarray(rows).view(dtype).astype(np.float32 if size == 4 else np.float64)
    out = values.reshape((int(msg.height), int(msg.width)) + ((2,) if channels == 2 else ()))
    _finite(out, "data")
    if channels == 1 and out.shape[0] == 1 and shape is None:
        out = out[0]  # a 1 x N single-channel features image is a vector
    if shape is not None:
        want = tuple(int(s) for s in shape)
        if int(np.prod(want)) != out.size:
            raise ConversionError("data", f"{out.size} feature values (shape {out.shape}) do not fit the expected "
                                          f"feature shape {want}: is the model the one the extractor uses?")
        out = out.reshape(want)
    return out


# --------------------------------------------------------------------------------------------- moves, poses
def move_to_msg(action_deg: Sequence[float] | np.ndarray, header: Header | Time | int | None = None) -> Vector3Stamped:
    """A core move ``[d_azimuth]`` or ``[d_azimuth, d_elevation]`` (degrees) as Vector3Stamped (radians)."""
    a = np.asarray(action_deg, dtype=np.float64).reshape(-1)
    if a.shape not in ((1,), (2,)):
        raise ConversionError("move", f"must have 1 (d_azimuth) or 2 (d_azimuth, d_elevation) components, got {a.shape}")
    _finite(a, "move")
    msg = Vector3Stamped()
    msg.header = _as_header(header, frames.OBJECT)
    msg.vector.x = math.radians(float(a[0]))
    msg.vector.y = math.radians(float(a[1])) if a.size == 2 else 0.0
    msg.vector.z = 0.0
    return msg


def msg_to_move(msg: Vector3Stamped, dims: int) -> np.ndarray:
    """A Vector3Stamped move (radians) as a core move of ``dims`` components (degrees)."""
    if dims not in (1, 2):
        raise ConversionError("dims", f"must be 1 or 2, got {dims}")
    v = np.array([msg.vector.x, msg.vector.y, msg.vector.z], dtype=np.float64)
    _finite(v, "vector")
    if v[2] != 0.0:
        raise ConversionError("vector.z", f"must be 0 (a move has only azimuth and elevation), got {v[2]}")
    if dims == 1 and v[1] != 0.0:
        raise ConversionError("vector.y", f"must be 0 in a 1-D (azimuth only) pose space, got {v[1]} rad")
    return np.degrees(v[:dims])


def _quat_from_yaw_pitch(yaw: float, pitch: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of R = Rz(yaw) * Ry(pitch)."""
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    return (-sy * sp, cy * sp, sy * cp, cy * cp)


def viewpoint_to_pose_msg(pose_deg: Sequence[float] | np.ndarray, header: Header | Time | int | None = None,
                          radius: float = 1.0, default_elevation_deg: float = 0.0) -> PoseStamped:
    """A viewpoint ``[azimuth]`` / ``[azimuth, elevation]`` (degrees) as the camera pose in ``avr_object``.

    Position ``radius * (cos el cos az, cos el sin az, sin el)``; orientation: camera body frame (x forward)
    looking at the origin, i.e. yaw = az + 180 deg, pitch = el. A 1-D viewpoint uses ``default_elevation_deg``.
    """
    p = np.asarray(pose_deg, dtype=np.float64).reshape(-1)
    if p.shape not in ((1,), (2,)):
        raise ConversionError("pose", f"must have 1 (azimuth) or 2 (azimuth, elevation) components, got {p.shape}")
    _finite(p, "pose")
    if not (math.isfinite(radius) and radius > 0):
        raise ConversionError("radius", f"must be a positive finite distance in metres, got {radius}")
    az = math.radians(float(p[0]))
    el = math.radians(float(p[1]) if p.size == 2 else float(default_elevation_deg))
    msg = PoseStamped()
    msg.header = _as_header(header, frames.OBJECT)
    msg.pose.position.x = radius * math.cos(el) * math.cos(az)
    msg.pose.position.y = radius * math.cos(el) * math.sin(az)
    msg.pose.position.z = radius * math.sin(el)
    q = _quat_from_yaw_pitch(az + math.pi, el)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = q
    return msg


def pose_msg_to_viewpoint(msg: PoseStamped, dims: int) -> np.ndarray:
    """The viewpoint (degrees; azimuth in [0, 360)) of a camera pose in ``avr_object`` (from its position)."""
    if dims not in (1, 2):
        raise ConversionError("dims", f"must be 1 or 2, got {dims}")
    pos = msg.pose.position
    xyz = np.array([pos.x, pos.y, pos.z], dtype=np.float64)
    _finite(xyz, "pose.position")
    if float(np.hypot(xyz[0], xyz[1])) <= 1e-12:
        raise ConversionError("pose.position", f"camera straight above/below the object has no azimuth: {xyz.tolist()}")
    az = math.degrees(math.atan2(xyz[1], xyz[0])) % 360.0
    el = math.degrees(math.atan2(xyz[2], math.hypot(xyz[0], xyz[1])))
    return np.array([az, el][:dims], dtype=np.float64)


# --------------------------------------------------------------------------------------------- belief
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


_PF = {np.dtype("<f4"): PointField.FLOAT32, np.dtype("<f8"): PointField.FLOAT64}
_PF_DTYPE = {PointField.FLOAT32: "<f4", PointField.FLOAT64: "<f8"}
_XYZ = ("x", "y", "z")
_EXACT_FIELDS = ("azimuth_deg", "elevation_deg")
EXACT_DEGREE_TOLERANCE_RAD = 1e-6


def _belief_fields(dims: int) -> tuple[str, ...]:
    return (*_XYZ, "class", "azimuth", "elevation", "weight") if dims == 2 else (*_XYZ, "class", "azimuth", "weight")


def belief_to_cloud(belief: Any, header: Header | Time | int | None = None, precision: str = "float32") -> PointCloud2:
    """A belief (``class_names``, ``classes``, ``poses`` in degrees, ``weights``) as PointCloud2.

    Fields x, y, z (float32, for viewers: the viewpoint on the shell of radius 1 + 0.5 * class), class, azimuth,
    elevation (2-D only), weight (radians; ``precision`` 'float32' or 'float64'). ``width`` = particles, ``height`` 1.
    With 'float64' also ``azimuth_deg`` (and ``elevation_deg``): the core's degrees bit for bit, which the decoder
    prefers (a degrees -> radians -> degrees round trip changes about one value in ten by an ulp).
    """
    if precision not in ("float32", "float64"):
        raise ConversionError("precision", f"must be 'float32' or 'float64', got {precision!r}")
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
    vdt = np.dtype("<f4" if precision == "float32" else "<f8")
    fields = _belief_fields(dims)
    if precision == "float64":
        fields = (*fields, *_EXACT_FIELDS[:dims])
    dtypes = [np.dtype("<f4")] * 4 + [vdt] * (len(fields) - 4)
    rec = np.zeros(m, dtype=np.dtype({"names": list(fields), "formats": dtypes}))
    az = np.radians(poses[:, 0])
    el = np.radians(poses[:, 1]) if dims == 2 else np.zeros(m)
    shell = 1.0 + CLASS_SHELL_STEP * classes
    rec["x"] = shell * np.cos(el) * np.cos(az)
    rec["y"] = shell * np.cos(el) * np.sin(az)
    rec["z"] = shell * np.sin(el)
    rec["class"] = classes
    rec["azimuth"] = az
    if dims == 2:
        rec["elevation"] = el
    rec["weight"] = weights
    if precision == "float64":  # the core's degrees bit for bit (a radian round trip is not exact)
        rec["azimuth_deg"] = poses[:, 0]
        if dims == 2:
            rec["elevation_deg"] = poses[:, 1]
    msg = PointCloud2()
    msg.header = _as_header(header, frames.OBJECT)
    msg.height, msg.width = 1, m
    offsets = np.cumsum([0] + [dt.itemsize for dt in dtypes[:-1]])
    msg.fields = [PointField(name=n, offset=int(off), datatype=_PF[dt], count=1)
                  for n, dt, off in zip(fields, dtypes, offsets)]
    msg.is_bigendian = False
    msg.point_step = rec.dtype.itemsize
    msg.row_step = msg.point_step * m
    msg.is_dense = True
    msg.data = rec.tobytes()
    return msg


def _check_belief_values(names: tuple[str, ...], classes: np.ndarray, poses: np.ndarray, weights: np.ndarray) -> None:
    if not names:
        raise ConversionError("class_names", "must name at least one class")
    _finite(poses, "poses")
    _finite(weights, "weights")
    if np.any(classes != np.round(classes)) or classes.min() < 0 or classes.max() >= len(names):
        raise ConversionError("class", f"must be integer indices in [0, {len(names)}) for classes {list(names)}, "
                                       f"got values in [{classes.min()}, {classes.max()}]")
    if np.any(weights < 0):
        raise ConversionError("weight", "must be non-negative")
    total = float(weights.sum())
    if abs(total - 1.0) > WEIGHT_SUM_TOLERANCE:
        raise ConversionError("weight", f"must sum to 1 (within {WEIGHT_SUM_TOLERANCE}), got {total:.6g}")


def cloud_to_belief(msg: PointCloud2, class_names: Sequence[str]) -> BeliefData:
    """A belief PointCloud2 as :class:`BeliefData` (poses in degrees, azimuth in [0, 360), weights renormalised).

    ``class_names`` come from the scenario (or the class_probabilities topic): the cloud carries indices only.
    """
    names = tuple(class_names)
    by_name = {f.name: f for f in msg.fields}
    dims = 2 if "elevation" in by_name else 1
    required = _belief_fields(dims)
    missing = [n for n in required if n not in by_name]
    if missing:
        raise ConversionError("fields", f"belief cloud lacks field(s) {missing}; expected {list(required)} "
                                        f"(have {[f.name for f in msg.fields]})")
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
    data = bytes(msg.data)
    if len(data) != int(msg.row_step) * int(msg.height):
        raise ConversionError("data", f"length {len(data)} != row_step * height = {int(msg.row_step) * int(msg.height)}")
    try:
        dt = np.dtype({"names": list(required), "formats": formats, "offsets": offsets, "itemsize": point_step})
    except ValueError as err:
        raise ConversionError("fields", f"overlapping or invalid field offsets: {err}") from None
    rec = np.frombuffer(data, dtype=dt, count=m)
    classes_f = rec["class"].astype(np.float64)
    _finite(classes_f, "class")
    poses_rad = np.stack([rec["azimuth"]] + ([rec["elevation"]] if dims == 2 else []), axis=1).astype(np.float64)
    _finite(poses_rad, "azimuth/elevation")
    weights = rec["weight"].astype(np.float64)
    _finite(weights, "weight")
    exact = [n for n in _EXACT_FIELDS[:dims] if n in by_name]
    if exact:
        if len(exact) != dims or any(by_name[n].datatype != PointField.FLOAT64 or by_name[n].count != 1 for n in exact):
            raise ConversionError("fields", f"exact degree fields must be {list(_EXACT_FIELDS[:dims])}, one FLOAT64 "
                                            f"value each, got {exact}")
        dt_deg = np.dtype({"names": exact, "formats": ["<f8"] * dims,
                           "offsets": [int(by_name[n].offset) for n in exact], "itemsize": point_step})
        deg = np.frombuffer(data, dtype=dt_deg, count=m)
        poses = np.stack([deg[n] for n in exact], axis=1).astype(np.float64)
        _finite(poses, "azimuth_deg/elevation_deg")
        off = np.abs(np.angle(np.exp(1j * (np.radians(poses) - poses_rad))))
        if np.any(off > EXACT_DEGREE_TOLERANCE_RAD):
            raise ConversionError("azimuth_deg", "the exact degree fields disagree with azimuth/elevation "
                                                 f"(up to {float(off.max()):.3g} rad)")
    else:
        poses = np.degrees(poses_rad)
    poses[:, 0] = np.mod(poses[:, 0], 360.0)
    _check_belief_values(names, classes_f, poses, weights)
    total = float(weights.sum())
    if abs(total - 1.0) > 1e-12:  # float32 storage: renormalise; exact float64 weights stay as they are
        weights = weights / total
    return BeliefData(names, classes_f.astype(np.int64), poses, weights)


# --------------------------------------------------------------------------------------------- class probabilities
def class_probabilities_to_msg(class_names: Sequence[str], probabilities: Sequence[float] | np.ndarray) -> Float32MultiArray:
    """p(class) as Float32MultiArray: one dimension, label ``class:<name>,<name>,...``, size K."""
    names = tuple(str(n) for n in class_names)
    p = np.asarray(probabilities, dtype=np.float64).reshape(-1)
    _check_names(names)
    if p.shape != (len(names),):
        raise ConversionError("data", f"must have one probability per class ({len(names)}), got {p.shape}")
    _check_probabilities(p)
    msg = Float32MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=CLASS_LABEL_PREFIX + ",".join(names), size=len(names), stride=len(names))]
    msg.layout.data_offset = 0
    msg.data = p.astype(np.float32).tolist()
    return msg


def _check_names(names: tuple[str, ...]) -> None:
    if not names:
        raise ConversionError("class_names", "must name at least one class")
    for n in names:
        if not n or "," in n or n != n.strip():
            raise ConversionError("class_names", f"class names must be non-empty, without commas or surrounding blanks, got {n!r}")
    if len(set(names)) != len(names):
        raise ConversionError("class_names", f"class names must be unique, got {list(names)}")


def _check_probabilities(p: np.ndarray) -> None:
    _finite(p, "data")
    if np.any(p < 0) or np.any(p > 1 + WEIGHT_SUM_TOLERANCE):
        raise ConversionError("data", f"probabilities must lie in [0, 1], got {p.tolist()}")
    if abs(float(p.sum()) - 1.0) > WEIGHT_SUM_TOLERANCE:
        raise ConversionError("data", f"probabilities must sum to 1 (within {WEIGHT_SUM_TOLERANCE}), got {float(p.sum()):.6g}")


def msg_to_class_probabilities(msg: Float32MultiArray) -> tuple[tuple[str, ...], np.ndarray]:
    """(class names, probabilities float64 (K,)) from a class-probabilities message."""
    dims = list(msg.layout.dim)
    if len(dims) != 1 or not dims[0].label.startswith(CLASS_LABEL_PREFIX):
        raise ConversionError("layout.dim", f"expected one dimension labelled '{CLASS_LABEL_PREFIX}<names>', "
                                            f"got {[d.label for d in dims]}")
    names = tuple(dims[0].label[len(CLASS_LABEL_PREFIX):].split(","))
    _check_names(names)
    if int(dims[0].size) != len(names):
        raise ConversionError("layout.dim[0].size", f"must equal the number of class names ({len(names)}), got {dims[0].size}")
    if int(msg.layout.data_offset) != 0:
        raise ConversionError("layout.data_offset", f"must be 0, got {msg.layout.data_offset}")
    p = np.asarray(msg.data, dtype=np.float64)
    if p.shape != (len(names),):
        raise ConversionError("data", f"must hold {len(names)} probabilities, got {p.size}")
    _check_probabilities(p)
    return names, p


# --------------------------------------------------------------------------------------------- joint states
def joint_state_to_msg(names: Sequence[str], positions_rad: Sequence[float] | np.ndarray,
                       header: Header | Time | int | None = None) -> JointState:
    names = [str(n) for n in names]
    q = np.asarray(positions_rad, dtype=np.float64).reshape(-1)
    if q.shape != (len(names),):
        raise ConversionError("position", f"must have one value per joint ({len(names)}), got {q.shape}")
    if len(set(names)) != len(names) or not all(names):
        raise ConversionError("name", f"joint names must be unique and non-empty, got {names}")
    _finite(q, "position")
    msg = JointState()
    msg.header = _as_header(header, frames.BASE)
    msg.name = names
    msg.position = q.tolist()
    return msg


def msg_to_joint_state(msg: JointState) -> tuple[tuple[str, ...], np.ndarray]:
    names = tuple(msg.name)
    q = np.asarray(msg.position, dtype=np.float64)
    if q.shape != (len(names),):
        raise ConversionError("position", f"must have one value per name ({len(names)}), got {q.size}")
    return names, _finite(q, "position")


# --------------------------------------------------------------------------------------------- JSON payloads
def _load_json(msg: String, kind: str) -> dict[str, Any]:
    try:
        d = json.loads(msg.data)
    except (json.JSONDecodeError, TypeError) as err:
        raise ConversionError("data", f"{kind} must be a JSON object: {err}") from None
    if not isinstance(d, dict):
        raise ConversionError("data", f"{kind} must be a JSON object, got {type(d).__name__}")
    return d


def _dump(d: dict[str, Any]) -> String:
    try:
        return String(data=json.dumps(d, allow_nan=False, sort_keys=True))
    except ValueError as err:
        raise ConversionError("data", f"cannot encode as JSON (NaN or inf?): {err}") from None


def _get(d: dict[str, Any], key: str, types: Any, kind: str, default: Any = ...) -> Any:
    if key not in d or d[key] is None:
        if default is ...:
            raise ConversionError(key, f"{kind} needs '{key}'")
        return default
    v = d[key]
    if isinstance(v, bool) and bool not in (types if isinstance(types, tuple) else (types,)):
        raise ConversionError(key, f"{kind} '{key}' has the wrong type: got {v!r}")
    if not isinstance(v, types):
        raise ConversionError(key, f"{kind} '{key}' has the wrong type: got {v!r}")
    return v


def _float(d: dict[str, Any], key: str, kind: str, default: Any = ...) -> Any:
    v = _get(d, key, (int, float), kind, default)
    if v is None or v is default:
        return v
    if not math.isfinite(v):
        raise ConversionError(key, f"{kind} '{key}' must be finite, got {v}")
    return float(v)


def _pose_list(d: dict[str, Any], key: str, kind: str, default: Any = ...) -> Any:
    v = _get(d, key, list, kind, default)
    if v is default:
        return v
    if len(v) not in (1, 2) or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        raise ConversionError(key, f"{kind} '{key}' must be a list of 1 or 2 numbers (degrees), got {v!r}")
    arr = np.asarray(v, dtype=np.float64)
    _finite(arr, key)
    return arr


@dataclass
class ResetRequest:
    """``sim/reset``: put ``object`` at ``pose_deg``; answered by an image with ``header``'s stamp."""

    object: str
    pose_deg: np.ndarray
    seed: int | None = None
    header: Header = field(default_factory=Header)

    def to_msg(self) -> String:
        if not isinstance(self.object, str) or not self.object:
            raise ConversionError("object", f"reset request needs an object (class) name, got {self.object!r}")
        pose = np.asarray(self.pose_deg, dtype=np.float64).reshape(-1)
        if pose.shape not in ((1,), (2,)):
            raise ConversionError("pose_deg", f"must have 1 or 2 components (degrees), got {pose.shape}")
        _finite(pose, "pose_deg")
        if self.seed is not None and (not isinstance(self.seed, (int, np.integer)) or self.seed < 0):
            raise ConversionError("seed", f"must be a non-negative int or None, got {self.seed!r}")
        return _dump({"header": header_to_dict(self.header), "object": self.object, "pose_deg": pose.tolist(),
                      "seed": None if self.seed is None else int(self.seed)})

    @classmethod
    def from_msg(cls, msg: String) -> ResetRequest:
        d = _load_json(msg, "reset request")
        obj = _get(d, "object", str, "reset request")
        if not obj:
            raise ConversionError("object", "reset request 'object' must be a non-empty class name")
        seed = _get(d, "seed", int, "reset request", None)
        if seed is not None and seed < 0:
            raise ConversionError("seed", f"must be non-negative, got {seed}")
        header = header_from_dict(d["header"]) if "header" in d else Header()
        return cls(obj, _pose_list(d, "pose_deg", "reset request"), seed, header)


@dataclass
class Status:
    """``sim/status``: ``level`` 'info' or 'error', a message saying what happened / what to do."""

    level: str
    message: str
    header: Header = field(default_factory=Header)
    extra: dict[str, Any] = field(default_factory=dict)

    LEVELS = ("info", "error")

    def to_msg(self) -> String:
        if self.level not in self.LEVELS:
            raise ConversionError("level", f"must be one of {self.LEVELS}, got {self.level!r}")
        clash = {"header", "level", "message"} & set(self.extra)
        if clash:
            raise ConversionError("extra", f"must not redefine {sorted(clash)}")
        return _dump({"header": header_to_dict(self.header), "level": self.level, "message": str(self.message),
                      **self.extra})

    @classmethod
    def from_msg(cls, msg: String) -> Status:
        d = _load_json(msg, "status")
        level = _get(d, "level", str, "status")
        if level not in cls.LEVELS:
            raise ConversionError("level", f"must be one of {cls.LEVELS}, got {level!r}")
        header = header_from_dict(d["header"]) if "header" in d else Header()
        extra = {k: v for k, v in d.items() if k not in ("header", "level", "message")}
        return cls(level, _get(d, "message", str, "status"), header, extra)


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

    REASONS = ("certainty", "t_max", "")

    def to_msg(self) -> String:
        if self.reason not in self.REASONS or (self.reason == "") == bool(self.done):
            raise ConversionError("reason", f"must be 'certainty' or 't_max' when done and '' otherwise, got "
                                            f"done={self.done} reason={self.reason!r}")
        if not 0.0 <= float(self.certainty) <= 1.0 + WEIGHT_SUM_TOLERANCE:
            raise ConversionError("certainty", f"must lie in [0, 1], got {self.certainty}")
        if int(self.t) < 1 or int(self.class_index) < 0:
            raise ConversionError("t/class_index", f"t (views fused) must be >= 1 and class_index >= 0, got t={self.t} "
                                                   f"class_index={self.class_index}")
        return _dump({"header": header_to_dict(self.header), "done": bool(self.done), "reason": self.reason,
                      "class": self.class_name, "class_index": int(self.class_index),
                      "certainty": float(self.certainty), "t": int(self.t)})

    @classmethod
    def from_msg(cls, msg: String) -> Verdict:
        d = _load_json(msg, "termination verdict")
        k = "termination verdict"
        v = cls(_get(d, "done", bool, k), _get(d, "reason", str, k), _get(d, "class", str, k),
                _get(d, "class_index", int, k), _float(d, "certainty", k), _get(d, "t", int, k),
                header_from_dict(_get(d, "header", dict, k)))
        v.to_msg()  # the same validation as on the way out
        return v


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
        pose = None if self.pose_deg is None else _finite(np.asarray(self.pose_deg, dtype=np.float64).reshape(-1), "pose_deg").tolist()
        err = None if self.pose_error_deg is None else float(self.pose_error_deg)
        return _dump({"header": header_to_dict(self.header), "episode": int(self.episode), "class": self.class_name,
                      "class_index": int(self.class_index), "certainty": float(self.certainty), "views": int(self.views),
                      "reason": self.reason, "pose_deg": pose, "true_class": self.true_class, "pose_error_deg": err})

    @classmethod
    def from_msg(cls, msg: String) -> Decision:
        d = _load_json(msg, "decision")
        k = "decision"
        out = cls(_get(d, "episode", int, k), _get(d, "class", str, k), _get(d, "class_index", int, k),
                  _float(d, "certainty", k), _get(d, "views", int, k), _get(d, "reason", str, k),
                  _pose_list(d, "pose_deg", k, None), _get(d, "true_class", str, k, None),
                  _float(d, "pose_error_deg", k, None), header_from_dict(_get(d, "header", dict, k)))
        out.to_msg()
        return out


@dataclass
class EpisodeStart:
    """``episode``: an episode begins; its stamp is the first capture's."""

    episode: int
    seed: int
    mode: str  # 'train' or 'recognize'
    header: Header = field(default_factory=Header)

    MODES = ("train", "recognize")

    def to_msg(self) -> String:
        if self.mode not in self.MODES:
            raise ConversionError("mode", f"must be one of {self.MODES}, got {self.mode!r}")
        if int(self.seed) < 0 or int(self.episode) < 0:
            raise ConversionError("seed/episode", f"must be non-negative, got seed={self.seed} episode={self.episode}")
        return _dump({"header": header_to_dict(self.header), "episode": int(self.episode), "seed": int(self.seed),
                      "mode": self.mode})

    @classmethod
    def from_msg(cls, msg: String) -> EpisodeStart:
        d = _load_json(msg, "episode start")
        k = "episode start"
        out = cls(_get(d, "episode", int, k), _get(d, "seed", int, k), _get(d, "mode", str, k),
                  header_from_dict(_get(d, "header", dict, k)))
        out.to_msg()
        return out


@dataclass
class NodeError:
    """``errors``: node ``node`` could not process the message with ``header``'s stamp."""

    node: str
    message: str
    header: Header = field(default_factory=Header)

    def to_msg(self) -> String:
        return _dump({"header": header_to_dict(self.header), "node": str(self.node), "message": str(self.message)})

    @classmethod
    def from_msg(cls, msg: String) -> NodeError:
        d = _load_json(msg, "node error")
        k = "node error"
        return cls(_get(d, "node", str, k), _get(d, "message", str, k), header_from_dict(_get(d, "header", dict, k)))
