"""The conversion error and the checks every message family shares (one definition each).

Every check raises :class:`ConversionError` naming the message field (or core value) that is wrong and
what was expected.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

WEIGHT_SUM_TOLERANCE = 1e-4
PRECISIONS = ("float32", "float64")


class ConversionError(ValueError):
    """A message (or a core value) cannot be converted; ``field`` names the offending field."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


def finite(values: np.ndarray, field: str) -> np.ndarray:
    """``values`` unchanged when every entry is finite; otherwise a ConversionError for ``field``."""
    if not np.isfinite(values).all():  # the ndarray method: no Python-level dispatch (a few per message)
        raise ConversionError(field, f"must be finite (no NaN or inf), got {np.asarray(values).ravel()[:8].tolist()}")
    return values


def check_precision(precision: str) -> None:
    """The wire precision of float payloads: 'float32' or 'float64'."""
    if precision not in PRECISIONS:
        raise ConversionError("precision", f"must be 'float32' or 'float64', got {precision!r}")


def check_dims(dims: int) -> None:
    """The number of pose components a decoder is asked for: 1 (azimuth) or 2 (azimuth, elevation)."""
    if dims not in (1, 2):
        raise ConversionError("dims", f"must be 1 or 2, got {dims}")


def pose_components(values: Sequence[float] | np.ndarray, field: str, components: str) -> np.ndarray:
    """A finite float64 vector of 1 or 2 angles (degrees); ``components`` says what they are in the error."""
    a = np.asarray(values, dtype=np.float64).reshape(-1)
    if a.shape not in ((1,), (2,)):
        raise ConversionError(field, f"must have {components}, got {a.shape}")
    return finite(a, field)


def require_classes(names: Sequence[str]) -> None:
    """At least one class name."""
    if not names:
        raise ConversionError("class_names", "must name at least one class")


def check_class_names(names: tuple[str, ...]) -> None:
    """Class names as the class-probabilities label carries them: non-empty, no commas or blanks, unique."""
    require_classes(names)
    for n in names:
        if not n or "," in n or n != n.strip():
            raise ConversionError("class_names", f"class names must be non-empty, without commas or surrounding blanks, got {n!r}")
    if len(set(names)) != len(names):
        raise ConversionError("class_names", f"class names must be unique, got {list(names)}")


def sums_to_one(values: np.ndarray, field: str, noun: str = "") -> None:
    """``values`` sum to 1 within :data:`WEIGHT_SUM_TOLERANCE`; ``noun`` (e.g. 'probabilities') opens the error."""
    total = float(values.sum())
    if abs(total - 1.0) > WEIGHT_SUM_TOLERANCE:
        lead = f"{noun} " if noun else ""
        raise ConversionError(field, f"{lead}must sum to 1 (within {WEIGHT_SUM_TOLERANCE}), got {total:.6g}")
