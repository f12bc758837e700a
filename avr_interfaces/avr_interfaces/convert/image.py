"""Camera images: core uint8 arrays <-> ``sensor_msgs/Image`` (mono8, rgb8, bgr8)."""
from __future__ import annotations

import numpy as np
from sensor_msgs.msg import Image

from .. import frames
from .checks import ConversionError
from .stamps import StampLike, as_header

IMAGE_ENCODINGS = ("mono8", "rgb8", "bgr8")


def image_to_msg(image: np.ndarray, header: StampLike | None = None, encoding: str | None = None) -> Image:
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
    return image_msg(a, header, enc, 1 if a.ndim == 2 else 3)


def image_msg(pixels: np.ndarray, header: StampLike | None, encoding: str, bytes_per_pixel: int) -> Image:
    """A little-endian Image of the contiguous ``(H, W[, C])`` array ``pixels`` in the camera optical frame."""
    msg = Image()
    msg.header = as_header(header, frames.CAMERA_OPTICAL)
    msg.height, msg.width = int(pixels.shape[0]), int(pixels.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = int(pixels.shape[1] * bytes_per_pixel)
    msg.data = pixels.tobytes()
    return msg


def image_rows(msg: Image, bytes_per_pixel: int) -> np.ndarray:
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
        return image_rows(msg, 1).copy()
    rgb = image_rows(msg, 3).reshape(int(msg.height), int(msg.width), 3)
    return np.ascontiguousarray(rgb[:, :, ::-1] if enc == "bgr8" else rgb)
