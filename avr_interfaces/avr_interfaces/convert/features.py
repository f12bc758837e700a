"""Feature vectors and wavelet blocks <-> ``sensor_msgs/Image`` (32FC1 / 32FC2, exact 64FC1 / 64FC2)."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from sensor_msgs.msg import Image

from .checks import ConversionError, check_precision, finite
from .image import image_msg, image_rows
from .stamps import StampLike

FEATURE_ENCODINGS = ("32FC1", "32FC2", "64FC1", "64FC2")


def features_to_msg(features: np.ndarray, header: StampLike | None = None, precision: str = "float32") -> Image:
    """A feature array as sensor_msgs/Image: ``(N,)`` -> 1 x N 32FC1, ``(H, W)`` -> 32FC1, ``(H, W, 2)`` -> 32FC2.

    Pass the source image's header so the features carry its stamp and frame. ``precision='float64'``
    sends 64FC1 / 64FC2 instead (exact core values; the in-graph nodes use it).
    """
    check_precision(precision)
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
    finite(values, "features")
    return image_msg(values, header, f"{bits}FC{channels}", (bits // 8) * channels)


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
    rows = image_rows(msg, size * channels)
    dtype = (">" if msg.is_bigendian else "<") + f"f{size}"
    values = np.ascontiguousarray(rows).view(dtype).astype(np.float32 if size == 4 else np.float64)
    out = values.reshape((int(msg.height), int(msg.width)) + ((2,) if channels == 2 else ()))
    finite(out, "data")
    if channels == 1 and out.shape[0] == 1 and shape is None:
        out = out[0]  # a 1 x N single-channel features image is a vector
    if shape is not None:
        want = tuple(int(s) for s in shape)
        if int(np.prod(want)) != out.size:
            raise ConversionError("data", f"{out.size} feature values (shape {out.shape}) do not fit the expected "
                                          f"feature shape {want}: is the model the one the extractor uses?")
        out = out.reshape(want)
    return out
