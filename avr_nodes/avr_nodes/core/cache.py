"""Where the project caches what it builds: the one rule for every package (docs/architecture.md).

The simulator's generated assets (the simulation package's), the object models and the experience bases
(``avr_nodes.assembly``) all live below :func:`default_cache_dir`, so a render and a model built from it
share one cache. :func:`remove_leftovers` clears what writers killed while saving left there. ROS-free.
"""
from __future__ import annotations

import os
from pathlib import Path

from . import files

__all__ = ["default_cache_dir", "remove_leftovers"]


def default_cache_dir() -> Path:
    """The project cache directory: ``$AVR_CACHE_DIR``, else ``$XDG_CACHE_HOME/avr``, else ``~/.cache/avr``."""
    if os.environ.get("AVR_CACHE_DIR"):
        return Path(os.environ["AVR_CACHE_DIR"])
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"]) / "avr"
    return Path.home() / ".cache" / "avr"


def remove_leftovers(cache_dir: str | os.PathLike[str] | None = None,
                     max_age_s: float = files.LEFTOVER_AGE_S) -> list[Path]:
    """Remove the temporary files of writers killed while saving (``core.files.remove_leftovers``: the names of
    ``write_npz``'s temporaries, older than ``max_age_s``) in the cache directory (default
    :func:`default_cache_dir`) and the directories directly below it (``models``, ``experience``, ...); returns
    the files removed."""
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    try:
        below = sorted(d for d in root.iterdir() if d.is_dir() and not d.is_symlink())
    except OSError:  # no cache yet
        return []
    return [p for d in (root, *below) for p in files.remove_leftovers(d, max_age_s)]
