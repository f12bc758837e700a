"""A camera's frame -> the model's input: crop to the model's field of view by the intrinsics, resize, encoding.
ROS-free.

The model's views (``ModelViewRenderer``) are ``width x height`` pixels with vertical field of view ``fov_deg`` and
square pixels. A camera of other intrinsics sees the same rays in the window of half-size
``(fx tan(hfov / 2), fy tan(vfov / 2))`` pixels around its principal point (``tan(hfov / 2) = tan(vfov / 2) *
width / height``); that window is cut out and resized (area interpolation), and the encoding converted (mono8
from colour by the luminance weights of ``cv2.COLOR_RGB2GRAY``). A camera of exactly the model's size and
intrinsics passes through unchanged.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class ModelInput:
    """What the model expects: size (pixels), vertical field of view (degrees) and encoding."""

    width: int
    height: int
    fov_deg: float
    encoding: str = "mono8"


@dataclass(frozen=True)
class Intrinsics:
    """Camera size and pinhole intrinsics (pixels; ROS convention: pixel centres at integer coordinates)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float


def crop_window(camera: Intrinsics, model: ModelInput) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) of the camera pixels that see the model's field of view; ValueError when the camera sees
    less than the model needs."""
    t = math.tan(math.radians(model.fov_deg) / 2.0)
    half_w, half_h = camera.fx * t * model.width / model.height, camera.fy * t
    left, top = camera.cx + 0.5 - half_w, camera.cy + 0.5 - half_h  # pixel edges, not centres
    x0, y0 = int(round(left)), int(round(top))
    x1, y1 = int(round(left + 2 * half_w)), int(round(top + 2 * half_h))
    if x0 < 0 or y0 < 0 or x1 > camera.width or y1 > camera.height or x1 - x0 < 2 or y1 - y0 < 2:
        raise ValueError(f"the camera ({camera.width}x{camera.height}, fx {camera.fx:.1f}, fy {camera.fy:.1f}) sees "
                         f"less than the model's field of view ({model.fov_deg:g} deg vertical at "
                         f"{model.width}x{model.height}): it would need pixels [{x0}, {x1}) x [{y0}, {y1}); use a "
                         f"wider lens or a scenario with a smaller fov_deg")
    return x0, y0, x1, y1


def to_model_input(image: np.ndarray, encoding: str, camera: Intrinsics, model: ModelInput) -> np.ndarray:
    """The camera frame ``image`` (uint8, (H, W) mono8 or (H, W, 3) rgb8 / bgr8) as the model's input."""
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.shape[:2] != (camera.height, camera.width):
        raise ValueError(f"camera frame is {img.dtype} {img.shape[:2]}, its CameraInfo says {camera.height}x"
                         f"{camera.width} uint8")
    x0, y0, x1, y1 = crop_window(camera, model)
    img = img[y0:y1, x0:x1]
    if img.shape[:2] != (model.height, model.width):
        img = cv2.resize(img, (model.width, model.height), interpolation=cv2.INTER_AREA)
    if model.encoding == "mono8" and img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY if encoding == "bgr8" else cv2.COLOR_RGB2GRAY)
    elif model.encoding != "mono8" and img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    elif model.encoding == "rgb8" and encoding == "bgr8":
        img = img[..., ::-1]
    return np.ascontiguousarray(img)
