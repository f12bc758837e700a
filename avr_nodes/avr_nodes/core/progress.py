"""Progress bars only on a terminal: a log file gets no carriage returns.

Every long loop of the package (model views, view statistics, training episodes, the experiment's episodes)
shows its bar through :func:`bar`. A bar is drawn when its caller asks for it *and* standard error (tqdm's
stream) is a terminal; :func:`hide` turns every bar of the process off (a command's ``--no-progress``).
"""
from __future__ import annotations

import sys
from collections.abc import Iterable
from typing import Any, TypeVar

from tqdm import tqdm

__all__ = ["bar", "hide", "shown"]

T = TypeVar("T")

_HIDDEN = False


def hide() -> None:
    """No progress bar in this process from now on (``--no-progress``)."""
    global _HIDDEN
    _HIDDEN = True


def shown(enabled: bool = True) -> bool:
    """Whether a bar its caller ``enabled`` is drawn: not hidden, and standard error is a terminal."""
    isatty = getattr(sys.stderr, "isatty", None)
    return bool(enabled and not _HIDDEN and isatty is not None and isatty())


def bar(iterable: Iterable[T] | None = None, *, enabled: bool = True, **options: Any) -> tqdm[T]:
    """A tqdm bar over ``iterable`` (``options``: tqdm's, e.g. ``desc``, ``unit``, ``total``), drawn only when
    :func:`shown`; otherwise a silent pass-through that still counts."""
    return tqdm(iterable, disable=not shown(enabled), **options)
