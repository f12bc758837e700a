"""Where the project caches what it builds: the one rule for every package (docs/architecture.md).

The simulator's generated assets (``avr_sim.assets``), the object models and the experience bases
(``avr_nodes.assembly``) all live below :func:`default_cache_dir`, so a render and a model built from it
share one cache. ROS-free.
"""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["default_cache_dir"]


def default_cache_dir() -> Path:
    """The project cache directory: ``$AVR_CACHE_DIR``, else ``$XDG_CACHE_HOME/avr``, else ``~/.cache/avr``."""
    if os.environ.get("AVR_CACHE_DIR"):
        return Path(os.environ["AVR_CACHE_DIR"])
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"]) / "avr"
    return Path.home() / ".cache" / "avr"
