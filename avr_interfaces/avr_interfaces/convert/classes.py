"""p(class) (Eq. 16) <-> ``std_msgs/Float32MultiArray``: one dimension labelled ``class:<name>,<name>,...``."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from std_msgs.msg import Float32MultiArray, MultiArrayDimension

from .checks import WEIGHT_SUM_TOLERANCE, ConversionError, check_class_names, finite, sums_to_one

CLASS_LABEL_PREFIX = "class:"


def class_probabilities_to_msg(class_names: Sequence[str], probabilities: Sequence[float] | np.ndarray) -> Float32MultiArray:
    """p(class) as Float32MultiArray: one dimension, label ``class:<name>,<name>,...``, size K."""
    names = tuple(str(n) for n in class_names)
    p = np.asarray(probabilities, dtype=np.float64).reshape(-1)
    check_class_names(names)
    if p.shape != (len(names),):
        raise ConversionError("data", f"must have one probability per class ({len(names)}), got {p.shape}")
    _check_probabilities(p)
    msg = Float32MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=CLASS_LABEL_PREFIX + ",".join(names), size=len(names), stride=len(names))]
    msg.layout.data_offset = 0
    msg.data = p.astype(np.float32).tolist()
    return msg


def _check_probabilities(p: np.ndarray) -> None:
    finite(p, "data")
    if (p < 0).any() or (p > 1 + WEIGHT_SUM_TOLERANCE).any():
        raise ConversionError("data", f"probabilities must lie in [0, 1], got {p.tolist()}")
    sums_to_one(p, "data", "probabilities")


def msg_to_class_probabilities(msg: Float32MultiArray) -> tuple[tuple[str, ...], np.ndarray]:
    """(class names, probabilities float64 (K,)) from a class-probabilities message."""
    dims = list(msg.layout.dim)
    if len(dims) != 1 or not dims[0].label.startswith(CLASS_LABEL_PREFIX):
        raise ConversionError("layout.dim", f"expected one dimension labelled '{CLASS_LABEL_PREFIX}<names>', "
                                            f"got {[d.label for d in dims]}")
    names = tuple(dims[0].label[len(CLASS_LABEL_PREFIX):].split(","))
    check_class_names(names)
    if int(dims[0].size) != len(names):
        raise ConversionError("layout.dim[0].size", f"must equal the number of class names ({len(names)}), got {dims[0].size}")
    if int(msg.layout.data_offset) != 0:
        raise ConversionError("layout.data_offset", f"must be 0, got {msg.layout.data_offset}")
    p = np.asarray(msg.data, dtype=np.float64)
    if p.shape != (len(names),):
        raise ConversionError("data", f"must hold {len(names)} probabilities, got {p.size}")
    _check_probabilities(p)
    return names, p
