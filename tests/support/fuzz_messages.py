"""Generated messages of every input type of the graph, for the fuzz tests (tests/reliability/test_fuzz_*.py).

Holds no tests. Each ``make_*(rng)`` builds one message from a numpy Generator: mostly near-valid messages
(a valid one, then mutated) and some garbage, with the attacks of issue 20 among them (duplicate cloud
fields, 1e300-rad moves, 5000-digit integers, 100 000 nested brackets, NaN everywhere). Hypothesis draws
the seeds (``SEEDS``) and shrinks them; one seed makes ``PER_EXAMPLE`` messages, so that 2000 messages per
type stay well under a minute on a shared 2-core machine.
"""
from __future__ import annotations

import json
from collections import Counter

import numpy as np
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from sensor_msgs.msg import Image, JointState, PointCloud2, PointField
from std_msgs.msg import Float32MultiArray, MultiArrayDimension, String

from avr_interfaces import conversions as cv

PER_EXAMPLE = 4
SEEDS = st.integers(0, 2**63 - 1)
U32 = 2**32 - 1
CLASSES = ("stripes_a", "stripes_b", "stripes_c")
FLOATS = np.array([np.nan, np.inf, -np.inf, 1e300, -1e300, 1e-300, 0.0, -0.0, 7.0, 3.4e38, -1.0, 2 * np.pi])
SENT: Counter[str] = Counter()  # messages generated per input type in this run


def fuzz_settings(examples: int) -> settings:
    """Seeded (derandomize), no example database, no deadline (a shared machine)."""
    return settings(max_examples=examples, derandomize=True, database=None, deadline=None,
                    suppress_health_check=list(HealthCheck))


def _pick(rng: np.random.Generator, options):
    return options[int(rng.integers(len(options)))]


def _float(rng: np.random.Generator) -> float:
    return float(_pick(rng, FLOATS)) if rng.random() < 0.4 else float(rng.normal(0, 10.0 ** rng.integers(-3, 6)))


def _header_stamp(msg, rng: np.random.Generator, stamp: int | None = None) -> None:
    ns = int(rng.integers(0, 10**12)) if stamp is None else stamp
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 10**9, ns % 10**9


# -- images and feature images --------------------------------------------------------------------------
ENCODINGS = (*cv.IMAGE_ENCODINGS, *cv.FEATURE_ENCODINGS, "16UC1", "8UC3", "", "rgba8", "mono16", "é")
BPP = {"mono8": 1, "rgb8": 3, "bgr8": 3, "32FC1": 4, "32FC2": 8, "64FC1": 8, "64FC2": 16}


def make_image(rng: np.random.Generator, width: int = 16, height: int = 16, valid_features: int = 0) -> Image:
    """A camera or feature image: any encoding, size, step and data length (``valid_features``: then, often, a
    well-formed 1 x N 64FC1 vector of N = valid_features or a multiple of it, with NaN / huge values)."""
    SENT["image"] += 1
    msg = Image()
    _header_stamp(msg, rng)
    if valid_features and rng.random() < 0.6:
        n = valid_features * int(_pick(rng, [1, 1, 1, 2, 3]))
        values = rng.normal(0, 1, n)
        if rng.random() < 0.3:
            values[rng.integers(n)] = _float(rng)
        return cv.features_to_msg(values, msg.header, precision="float64") if np.all(np.isfinite(values)) else \
            _raw_features(msg, values)
    msg.encoding = str(_pick(rng, ENCODINGS))
    big = rng.random() < 0.05
    msg.height = int(_pick(rng, [U32, 2**31, 0])) if big else int(_pick(rng, [height, height, 0, 1, 12, 33]))
    msg.width = int(rng.integers(0, 40)) if rng.random() < 0.3 else width
    msg.is_bigendian = int(rng.random() < 0.2)
    bpp = BPP.get(msg.encoding, int(_pick(rng, [1, 2, 3, 4])))
    if not big and rng.random() < 0.7:
        msg.step = msg.width * bpp + int(_pick(rng, [0, 0, 0, 1, 7]))
        n = msg.step * msg.height + int(_pick(rng, [0, 0, 0, 0, -1, 1, 64]))
    else:
        msg.step = int(_pick(rng, [0, 1, 17, 400, U32]))
        n = int(rng.integers(0, 600))
    msg.data = rng.integers(0, 256, max(n, 0), dtype=np.uint8).tobytes()
    return msg


def _raw_features(msg: Image, values: np.ndarray) -> Image:
    msg.encoding, msg.height, msg.width, msg.step = "64FC1", 1, values.size, 8 * values.size
    msg.data = values.astype("<f8").tobytes()
    return msg


# -- belief clouds ----------------------------------------------------------------------------------------
FIELD_NAMES = ("x", "y", "z", "class", "azimuth", "elevation", "weight", "azimuth_deg", "elevation_deg", "rgb", "")


class _Belief:
    def __init__(self, rng: np.random.Generator, m: int, dims: int, names: tuple[str, ...]) -> None:
        w = rng.random(m) + 1e-3
        self.class_names = names
        self.classes = rng.integers(0, len(names), m)
        self.poses = np.column_stack([rng.uniform(0, 360, m)] + ([rng.uniform(10, 80, m)] if dims == 2 else []))
        self.weights = w / w.sum()


def valid_cloud(rng: np.random.Generator, dims: int = 1, names: tuple[str, ...] = CLASSES, stamp: int = 0,
                m: int = 30) -> PointCloud2:
    """A well-formed belief cloud of ``m`` random particles (float64, with the exact degree fields)."""
    return cv.belief_to_cloud(_Belief(rng, m, dims, names), stamp, precision="float64")


def make_cloud(rng: np.random.Generator, dims: int | None = None, names: tuple[str, ...] = CLASSES,
               stamp: int | None = None) -> PointCloud2:
    """A valid belief cloud, then (mostly) mutated: fields duplicated, dropped, moved, retyped; sizes, steps and
    data changed; NaN / out-of-range values written into the points."""
    SENT["cloud"] += 1
    m = int(rng.integers(1, 40))
    d = int(rng.integers(1, 3)) if dims is None else dims
    msg = cv.belief_to_cloud(_Belief(rng, m, d, names), 0, precision=str(_pick(rng, ["float32", "float64"])))
    _header_stamp(msg, rng, stamp)
    fields = list(msg.fields)
    for _ in range(int(_pick(rng, [0, 1, 1, 2, 3]))):
        kind = str(_pick(rng, ["dup", "drop", "offset", "type", "count", "add", "step", "width", "height", "row",
                               "data", "bigendian", "values", "values"]))
        i = int(rng.integers(len(fields))) if fields else 0
        if kind == "dup" and fields:
            f = fields[i]
            fields.append(PointField(name=f.name, offset=int(rng.integers(0, 64)), datatype=f.datatype, count=1))
        elif kind == "drop" and fields:
            fields.pop(i)
        elif kind == "offset" and fields:
            fields[i].offset = int(_pick(rng, [0, 3, 4, 8, 40, 80, U32]))
        elif kind == "type" and fields:
            fields[i].datatype = int(rng.integers(0, 10))
        elif kind == "count" and fields:
            fields[i].count = int(_pick(rng, [0, 2, 3, U32]))
        elif kind == "add":
            fields.append(PointField(name=str(_pick(rng, FIELD_NAMES)), offset=int(rng.integers(0, 80)),
                                     datatype=int(rng.integers(1, 9)), count=1))
        elif kind == "step":
            msg.point_step = int(_pick(rng, [0, 1, 4, 24, 80, U32]))
        elif kind == "width":
            msg.width = int(_pick(rng, [0, 1, m + 1, U32]))
        elif kind == "height":
            msg.height = int(_pick(rng, [0, 2, U32]))
        elif kind == "row":
            msg.row_step = int(_pick(rng, [0, 1, msg.row_step + 1, U32]))
        elif kind == "data":
            msg.data = rng.integers(0, 256, int(rng.integers(0, 400)), dtype=np.uint8).tobytes()
        elif kind == "bigendian":
            msg.is_bigendian = True
        else:  # garbage values in place: NaN weights, class 7, an azimuth of 1e300, ...
            data = bytearray(bytes(msg.data))
            for _ in range(int(rng.integers(1, 4))):
                if len(data) >= 8:
                    j = int(rng.integers(0, len(data) - 7))
                    with np.errstate(over="ignore"):  # 1e300 as float32 is inf: wanted
                        data[j:j + 8] = np.float64(_float(rng)).tobytes() if rng.random() < 0.5 else \
                            np.float32(_float(rng)).tobytes() * 2
            msg.data = bytes(data)
    msg.fields = fields
    return msg


# -- moves, camera poses, class probabilities, joint states ---------------------------------------------
def make_move(rng: np.random.Generator, stamp: int | None = None, dims: int = 1) -> Vector3Stamped:
    """A move: mostly a plausible one (radians), often with NaN / inf / 1e300 / a z or y component."""
    SENT["move"] += 1
    msg = Vector3Stamped()
    _header_stamp(msg, rng, stamp)
    v = [float(rng.normal(0, 1)), float(rng.normal(0, 0.3)) if dims == 2 else 0.0, 0.0]
    for _ in range(int(_pick(rng, [0, 1, 1, 2]))):
        v[int(rng.integers(3))] = _float(rng)
    msg.vector.x, msg.vector.y, msg.vector.z = v
    return msg


def make_pose(rng: np.random.Generator) -> PoseStamped:
    SENT["pose"] += 1
    msg = PoseStamped()
    _header_stamp(msg, rng)
    p = msg.pose.position
    p.x, p.y, p.z = (_float(rng) if rng.random() < 0.5 else float(rng.normal()) for _ in range(3))
    return msg


LABELS = ("class:a,b,c", "class:a", "class:", "class:a,a", "class: a,b", "class:a,,b", "nope", "")


def make_probabilities(rng: np.random.Generator) -> Float32MultiArray:
    SENT["probabilities"] += 1
    msg = Float32MultiArray()
    k = int(rng.integers(0, 4))
    msg.layout.dim = [MultiArrayDimension(label=str(_pick(rng, LABELS)), size=int(_pick(rng, [0, 1, 3, U32])),
                                          stride=int(_pick(rng, [0, 3, U32]))) for _ in range(k)]
    msg.layout.data_offset = int(_pick(rng, [0, 0, 0, 1, U32]))
    p = rng.random(int(rng.integers(0, 5)))
    p = p / p.sum() if p.size and rng.random() < 0.7 else p
    if p.size and rng.random() < 0.3:
        p[rng.integers(p.size)] = float(_pick(rng, [np.nan, np.inf, -1.0, 3e38]))
    msg.data = p.astype(np.float32).tolist()
    return msg


def make_joint_state(rng: np.random.Generator) -> JointState:
    SENT["joint_state"] += 1
    msg = JointState()
    msg.name = [str(_pick(rng, ["j1", "j2", "", "j1 ", "é"])) for _ in range(int(rng.integers(0, 5)))]
    msg.position = [_float(rng) for _ in range(int(rng.integers(0, 5)))]
    return msg


# -- JSON payloads ------------------------------------------------------------------------------------------
KEYS = ("header", "object", "pose_deg", "seed", "level", "message", "done", "reason", "class", "class_index",
        "certainty", "t", "episode", "views", "true_class", "pose_error_deg", "mode", "scenario", "fingerprints",
        "node", "role", "fingerprint", "settings", "parameters")
LEAVES = (None, True, False, 0, 1, -1, 2, 2**31, 2**63, 2**70, -(2**40), 0.5, 1e300, "", "a", "stripes_a",
          "info", "error", "train", "recognize", "certainty", "t_max", [], {}, [0.0], [10.0, 45.0], [1, 2, 3])


def _json_value(rng: np.random.Generator, depth: int = 0):
    r = rng.random()
    if depth < 3 and r < 0.15:
        return [_json_value(rng, depth + 1) for _ in range(int(rng.integers(0, 3)))]
    if depth < 3 and r < 0.3:
        return {str(_pick(rng, KEYS)): _json_value(rng, depth + 1) for _ in range(int(rng.integers(0, 3)))}
    if r < 0.4:
        return _float(rng) if rng.random() < 0.5 else int(rng.integers(-5, 10**6))
    return _pick(rng, LEAVES)


def _json_header(rng: np.random.Generator, stamp: int | None):
    if rng.random() < 0.15:
        return _json_value(rng)
    ns = int(rng.integers(0, 10**12)) if stamp is None else stamp
    sec, nanosec = ns // 10**9, ns % 10**9
    if rng.random() < 0.15:
        sec = _pick(rng, [-1, 2**31, 2**40, 1.5, "1", None, True])
    if rng.random() < 0.1:
        nanosec = _pick(rng, [-1, 10**9, 2.5, None])
    return {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": _pick(rng, ["", "avr_object", 3])}


def payload_text(rng: np.random.Generator, valid: dict | None = None, stamp: int | None = None) -> str:
    """A ``std_msgs/String`` payload: mostly a JSON object of payload keys (``valid``: a valid payload's dict,
    then some keys replaced), some plain JSON, text, a 5000-digit integer, 100 000 nested brackets, a 2 MB
    string."""
    r = rng.random()
    if r < 0.03:
        return '{"header": ' + "9" * int(rng.integers(4300, 6000)) + "}"
    if r < 0.06:
        n = int(_pick(rng, [1200, 100_000]))
        return "[" * n + "]" * int(_pick(rng, [n, 0]))
    if r < 0.07:
        return json.dumps({"header": _json_header(rng, stamp), "node": "x", "message": "m" * 2_000_000})
    if r < 0.12:
        return str(_pick(rng, ["", "{", "null", "[]", "NaN", '{"a": NaN}', "\x00", "é" * 5]))
    if r < 0.17:
        return json.dumps(_json_value(rng))
    d = dict(valid) if valid is not None and rng.random() < 0.7 else {}
    if "header" not in d or rng.random() < 0.3:
        d["header"] = _json_header(rng, stamp)
    for _ in range(int(_pick(rng, [0, 1, 1, 2, 4]))):
        key = str(_pick(rng, KEYS))
        if rng.random() < 0.15:
            d.pop(key, None)
        else:
            d[key] = _json_value(rng)
    return json.dumps(d, allow_nan=True)


def make_string(rng: np.random.Generator, valid: dict | None = None, stamp: int | None = None) -> String:
    SENT["string"] += 1
    return String(data=payload_text(rng, valid, stamp))
