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
    less than the model needs (also for intrinsics so large that the window is no finite pixel range)."""
    t = math.tan(math.radians(model.fov_deg) / 2.0)
    half_w, half_h = camera.fx * t * model.width / model.height, camera.fy * t
    left, top = camera.cx + 0.5 - half_w, camera.cy + 0.5 - half_h  # pixel edges, not centres
    right, bottom = left + 2 * half_w, top + 2 * half_h
    edges = (left, top, right, bottom)
    # edges beyond the image by more than its size are refused before rounding (inf, 1e308: no integer pixel)
    inside = all(math.isfinite(e) and abs(e) <= 2.0 * (camera.width + camera.height) for e in edges)
    x0, y0, x1, y1 = (int(round(e)) for e in edges) if inside else (0, 0, 0, 0)
    if not inside or x0 < 0 or y0 < 0 or x1 > camera.width or y1 > camera.height or x1 - x0 < 2 or y1 - y0 < 2:
        need = f"[{left:.6g}, {right:.6g}) x [{top:.6g}, {bottom:.6g})"
        raise ValueError(f"the camera ({camera.width}x{camera.height}, fx {camera.fx:.6g}, fy {camera.fy:.6g}) sees "
                         f"less than the model's field of view ({model.fov_deg:g} deg vertical at "
                         f"{model.width}x{model.height}): it would need pixels {need}; use a "
                         f"wider lens or a scenario with a smaller fov_deg")
    return x0, y0, x1, y1


def check_intrinsics(camera: Intrinsics, model: ModelInput) -> None:
    """ValueError naming the defect unless ``camera`` is a plausible camera for ``model``: a positive size, finite
    positive focal lengths, the principal point inside the image, and a field of view that holds the model's
    (:func:`crop_window` of at least 2 x 2 pixels inside the image)."""
    if camera.width <= 0 or camera.height <= 0:
        raise ValueError(f"camera size must be positive, got {camera.width}x{camera.height}")
    values = {"fx": camera.fx, "fy": camera.fy, "cx": camera.cx, "cy": camera.cy}
    bad = [f"{k} {v}" for k, v in values.items() if not math.isfinite(v)]
    if bad:
        raise ValueError(f"intrinsics must be finite, got {', '.join(bad)}")
    if camera.fx <= 0 or camera.fy <= 0:
        raise ValueError(f"focal lengths must be positive, got fx {camera.fx:.6g}, fy {camera.fy:.6g}")
    if not (-0.5 <= camera.cx <= camera.width - 0.5 and -0.5 <= camera.cy <= camera.height - 0.5):
        raise ValueError(f"the principal point ({camera.cx:.6g}, {camera.cy:.6g}) lies outside the "
                         f"{camera.width}x{camera.height} image")
    crop_window(camera, model)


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
