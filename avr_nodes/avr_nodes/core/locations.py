"""Where the shipped configuration files are: the one place both the scenarios (``core.scenario``) and the arm
configurations (``core.arm_config``) look them up. Imports nothing of avr, so any core module can import it.
"""
from __future__ import annotations

import os
from pathlib import Path


def config_dir() -> Path:
    """The shipped configuration files: the source tree's ``avr_nodes/config``, else an installed
    ``share/avr_nodes/config`` (an install prefix above this file, or one on ``AMENT_PREFIX_PATH``)."""
    here = Path(__file__).resolve()
    src = here.parents[2] / "config"
    if src.is_dir():
        return src
    prefixes = list(here.parents) + [Path(x) for x in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if x]
    for prefix in prefixes:
        share = prefix / "share" / "avr_nodes" / "config"
        if share.is_dir():
            return share
    return src


def arms_dir() -> Path:
    """The shipped arm configurations (``<config>/arms``)."""
    return config_dir() / "arms"
