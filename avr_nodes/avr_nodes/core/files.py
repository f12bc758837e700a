"""Writing files safely: a place checked before the work starts, and ``.npz`` archives written atomically.

:func:`check_writable_dir` is called by the commands (``planner --out/--runs-dir``, ``experiment --out``) at
start-up, so a path under a file, a read-only place or a full disk is named before any episode runs, not after
the first. :func:`write_npz` writes a temporary file next to the target and renames it over the target; a
failure (a full disk, a read-only cache) removes the temporary file and raises :class:`FileWriteError`
naming the path and what to do, never a bare ``OSError``. A writer killed while it writes (SIGKILL, power loss)
leaves its temporary file behind; :func:`remove_leftovers` removes the temporary files of ``write_npz``'s naming
older than :data:`LEFTOVER_AGE_S` (a live writer's are younger) and nothing else: ``write_npz`` calls it for the
target's directory before it writes, ``ObjectModel.load`` for the model's. ROS-free.
"""
from __future__ import annotations

import errno
import os
import re
import shutil
import stat
import tempfile
import time
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

__all__ = ["LEFTOVER_AGE_S", "MIN_FREE_BYTES", "TEMPORARY_NAMES", "FileWriteError", "check_writable_dir",
           "leftovers", "remove_leftovers", "write_npz"]

#: the least free space a place to write needs (a model or an experience base is a few MB)
MIN_FREE_BYTES = 16 * 1024 * 1024
#: a temporary file of ``write_npz`` older than this (seconds since its last change) is a dead writer's: a write
#: takes seconds
LEFTOVER_AGE_S = 600.0
#: the names of ``write_npz``'s temporary files: ``<target>.npz.<8 characters>.tmp.npz`` (its default, made by
#: ``tempfile.mkstemp``) and ``.<target>.npz.<pid>.tmp.npz`` (``core.experience.atomic_savez``'s)
TEMPORARY_NAMES = (re.compile(r"^.+\.npz\.[a-z0-9_]{8}\.tmp\.npz$"), re.compile(r"^\..+\.npz\.\d+\.tmp\.npz$"))


class FileWriteError(OSError):
    """A place cannot be written (under a file, read-only, full); the message names the path and what to do.

    ``errno`` is the cause's (ENOSPC, EROFS, ENOTDIR, ...); ``str()`` is the message alone."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(code, message)
        self.message = message

    def __str__(self) -> str:
        return self.message


def _advice(err: OSError) -> str:
    if err.errno == errno.ENOSPC:
        return "the disk is full: free some space or choose another place"
    if err.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return "it is not writable: fix its permissions or choose another place"
    if err.errno in (errno.ENOTDIR, errno.EEXIST):
        return "a file is in the way: remove it or choose another place"
    return "choose another place"


def check_writable_dir(path: str | os.PathLike[str], what: str, min_free_bytes: int = MIN_FREE_BYTES) -> Path:
    """Create directory ``path`` (and its parents) if needed and prove it writable with a probe file.

    ``what`` names the place in the error (e.g. "--out"). Raises :class:`FileWriteError` when a file is in
    the way, the place is read-only or has less than ``min_free_bytes`` free.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise FileWriteError(errno.ENOTDIR, f"{what} {p} is a file, not a directory: remove it or choose another place")
    for parent in p.parents:  # the first existing ancestor must be a directory
        if parent.exists():
            if not parent.is_dir():
                raise FileWriteError(errno.ENOTDIR, f"{what} {p} cannot be created: {parent} is a file, not a "
                                                    "directory; remove it or choose another place")
            break
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".avr-write-check.", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise FileWriteError(err.errno or errno.EIO, f"{what} {p} cannot be written ({err.strerror or err}): "
                                                     f"{_advice(err)}") from None
    free = shutil.disk_usage(p).free
    if free < min_free_bytes:
        raise FileWriteError(errno.ENOSPC, f"{what} {p} has only {free // 1024} KiB free (at least "
                                           f"{min_free_bytes // (1024 * 1024)} MiB needed): free some space or "
                                           "choose another place")
    return p


def leftovers(directory: str | os.PathLike[str], max_age_s: float = LEFTOVER_AGE_S) -> list[Path]:
    """The temporary files of :func:`write_npz` in ``directory`` (not below it) unchanged for more than
    ``max_age_s`` seconds: regular files (no links) whose name is one of :data:`TEMPORARY_NAMES`."""
    d = Path(directory)
    try:
        entries = list(os.scandir(d))
    except OSError:  # no such directory, not readable: nothing to find
        return []
    now = time.time()
    out = []
    for e in entries:
        if not any(p.match(e.name) for p in TEMPORARY_NAMES):
            continue
        try:
            st = e.stat(follow_symlinks=False)
        except OSError:
            continue
        if stat.S_ISREG(st.st_mode) and now - st.st_mtime > max_age_s:
            out.append(d / e.name)
    return sorted(out)


def remove_leftovers(directory: str | os.PathLike[str], max_age_s: float = LEFTOVER_AGE_S) -> list[Path]:
    """Remove :func:`leftovers` of ``directory``; returns the files removed (one that cannot be removed, e.g. in a
    read-only place, is left and not returned)."""
    removed = []
    for path in leftovers(directory, max_age_s):
        try:
            path.unlink()
        except OSError:
            continue
        removed.append(path)
    return removed


def write_npz(path: str | os.PathLike[str], arrays: Mapping[str, np.ndarray], what: str = "file",
              compressed: bool = False, tmp_name: Callable[[Path], Path] | None = None) -> Path:
    """Write ``arrays`` to ``path`` (.npz) atomically: a temporary ``.tmp.npz`` beside it, then a rename.

    ``tmp_name`` chooses the temporary file (default: a unique name beside ``path``). On any failure the
    temporary file is removed and an ``OSError`` becomes :class:`FileWriteError` naming ``what``, the path and
    what to do; the target is left as it was. Dead writers' temporary files in the directory go first
    (:func:`remove_leftovers`).
    """
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        remove_leftovers(p.parent)
        if tmp_name is None:
            fd, name = tempfile.mkstemp(prefix=p.name + ".", suffix=".tmp.npz", dir=p.parent)
            os.close(fd)
            tmp = Path(name)
        else:
            tmp = tmp_name(p)
    except OSError as err:
        raise FileWriteError(err.errno or errno.EIO, f"cannot write the {what} {p} ({err.strerror or err}): "
                                                     f"{_advice(err)}") from None
    try:
        (np.savez_compressed if compressed else np.savez)(tmp, **arrays)  # type: ignore[arg-type]
        os.replace(tmp, p)
    except OSError as err:
        raise FileWriteError(err.errno or errno.EIO, f"cannot write the {what} {p} ({err.strerror or err}): "
                                                     f"{_advice(err)}; nothing was written") from None
    finally:
        if tmp.exists():
            tmp.unlink()
    return p
