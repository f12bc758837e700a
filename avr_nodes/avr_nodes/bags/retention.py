"""Bag retention: the runs directory keeps the newest bags only (``--keep-bags N``, ``--keep-gb G``).

A run's bag is a directory ``<runs_dir>/<UTC time>_<scenario>`` (``layout.default_bag_path``) with
a ``metadata.yaml``; the names sort by time. :func:`prune` removes the oldest such directories until
at most ``keep`` bags and at most ``max_bytes`` bytes are left, never the one named ``protect``
(the bag just written) and nothing that is no bag (another file or folder in the directory).
ROS-free.
"""
from __future__ import annotations

import re
import shutil
from pathlib import Path

__all__ = ["bags_in", "bag_bytes", "prune"]

_NAME = re.compile(r"^\d{8}T\d{6}_\d{6}Z_")


def _is_bag(p: Path) -> bool:
    return p.is_dir() and not p.is_symlink() and bool(_NAME.match(p.name)) \
        and (p / "metadata.yaml").is_file()


def bags_in(runs_dir: str | Path) -> list[Path]:
    """The run bags below ``runs_dir``, oldest first."""
    root = Path(runs_dir)
    return sorted(p for p in root.iterdir() if _is_bag(p)) if root.is_dir() else []


def bag_bytes(bag: Path) -> int:
    return sum(f.stat().st_size for f in bag.rglob("*") if f.is_file() and not f.is_symlink())


def prune(runs_dir: str | Path, keep: int | None = None, max_bytes: int | None = None,
          protect: Path | None = None) -> list[Path]:
    """Remove the oldest bags of ``runs_dir`` beyond ``keep`` bags or ``max_bytes`` bytes (None: no
    limit); returns the bags removed."""
    if keep is not None and keep < 1:
        raise ValueError(f"keep must be >= 1 (the bag of this run), got {keep}")
    bags = bags_in(runs_dir)
    sizes = {b: bag_bytes(b) for b in bags}
    total, count, removed = sum(sizes.values()), len(bags), []
    for bag in bags:  # oldest first
        over = (keep is not None and count > keep) or (max_bytes is not None and total > max_bytes)
        if not over:
            break
        if protect is not None and bag.resolve() == Path(protect).resolve():
            continue
        shutil.rmtree(bag, ignore_errors=True)
        removed.append(bag)
        total, count = total - sizes[bag], count - 1
    return removed
