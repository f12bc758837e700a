"""What a bag is here: rosbag2 (format version 9) with MCAP storage and the ROS 2 Jazzy typestore.

A bag is a directory ``<runs_dir>/<UTC time>_<scenario>/`` (see :func:`default_bag_path`) holding
``metadata.yaml`` and one ``.mcap`` file: rosbag2 format version 9, storage identifier ``mcap``, message
types and RIHS01 type hashes from the ROS 2 Jazzy typestore, so ``ros2 bag info`` / ``ros2 bag play`` on
a ROS 2 install read it, and so do the ``mcap`` tools. ROS-free (the ``rosbags`` library).
"""
from __future__ import annotations

import re
from datetime import UTC, datetime
from functools import lru_cache
from pathlib import Path
from typing import Literal

from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

BAG_VERSION: Literal[9] = 9
"""rosbag2 metadata version written (the version of ROS 2 Jazzy's rosbag2)."""
STORAGE_ID = "mcap"
TYPESTORE = Stores.ROS2_JAZZY
DEFAULT_RUNS_DIR = Path("runs")
"""Default runs directory (relative to the working directory): ``./runs``."""


class BagError(RuntimeError):
    """A bag cannot be read or written; the message names the file (and topic) and what to do."""


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """The message typestore matching ROS 2 Jazzy (definitions and RIHS01 hashes)."""
    return get_typestore(TYPESTORE)


_SAFE = re.compile(r"[^A-Za-z0-9_.-]+")


def default_bag_path(runs_dir: str | Path = DEFAULT_RUNS_DIR, scenario: str = "run",
                     now: datetime | None = None) -> Path:
    """``<runs_dir>/<YYYYmmddTHHMMSS_ffffffZ>_<scenario>``: one new bag directory per run.

    The time is UTC; the scenario name (a scenario file: its stem) is reduced to ``[A-Za-z0-9_.-]``. If the directory exists
    already (two runs in the same microsecond), a counter is appended. The directory is not created.
    """
    if not str(scenario).strip():
        raise ValueError("default_bag_path: scenario must be a non-empty name, e.g. 'cups'")
    stamp = (now or datetime.now(UTC)).astimezone(UTC).strftime("%Y%m%dT%H%M%S_%fZ")
    label = str(scenario).strip()
    if "/" in label or label.endswith((".yaml", ".yml")):  # a scenario file: its name without the suffix
        label = Path(label).stem
    name = f"{stamp}_{_SAFE.sub('-', label).strip('-') or 'run'}"
    path = Path(runs_dir) / name
    n = 2
    while path.exists():
        path = Path(runs_dir) / f"{name}_{n}"
        n += 1
    return path

