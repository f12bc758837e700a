"""Writing files safely: a place checked before the work starts, and ``.npz`` archives written atomically.

:func:`check_writable_dir` is called by the commands (``planner --out/--runs-dir``, ``experiment --out``) at
start-up, so a path under a file, a read-only place or a full disk is named before any episode runs, not after
the first. :func:`write_npz` writes a temporary file next to the target and renames it over the target; a
failure (a full disk, a read-only cache) removes the temporary file and raises :class:`FileWriteError`
naming the path and what to do, never a bare ``OSError``. ROS-free.
"""
from __future__ import annotations

import errno
import os
import shutil
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

__all__ = ["MIN_FREE_BYTES", "FileWriteError", "check_writable_dir", "write_npz"]

#: the least free space a place to write needs (a model or an experience base is a few MB)
MIN_FREE_BYTES = 16 * 1024 * 1024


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


def write_npz(path: str | os.PathLike[str], arrays: Mapping[str, np.ndarray], what: str = "file",
              compressed: bool = False, tmp_name: Callable[[Path], Path] | None = None) -> Path:
    """Write ``arrays`` to ``path`` (.npz) atomically: a temporary ``.tmp.npz`` beside it, then a rename.

    ``tmp_name`` chooses the temporary file (default: a unique name beside ``path``). On any failure the
    temporary file is removed and an ``OSError`` becomes :class:`FileWriteError` naming ``what``, the path and
    what to do; the target is left as it was.
    """
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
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
