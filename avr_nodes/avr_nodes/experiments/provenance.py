"""Where a run's numbers come from: the commit and whether the tree was dirty, the package versions, the command line,
the machine and the wall time (``provenance``), and the per-episode records a summary is computed from
(``episodes.jsonl``: ``write_episodes`` / ``read_episodes``).

A run folder under ``docs/results`` must name the commit that made it: ``check_results_tree`` refuses to write there
from a tree with uncommitted changes (docs/results/README.md).
"""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from .records import EpisodeRecord

__all__ = ["EPISODES_FILE", "EPISODES_FORMAT_VERSION", "EPISODES_READABLE_VERSIONS", "PACKAGES",
           "SEED_ROLES", "DirtyTreeError", "GitState", "SeedRoleError", "check_results_tree",
           "check_seed_role", "git_state", "provenance", "read_episodes", "under_results",
           "write_episodes"]

#: the per-episode records of a run folder, one JSON object a line after a header line
EPISODES_FILE = "episodes.jsonl"
#: the version of ``episodes.jsonl``'s schema (docs/results/README.md); 2 added ``train_seed``
EPISODES_FORMAT_VERSION = 2
#: the versions ``read_episodes`` reads (version 1's records have no ``train_seed``: read as None)
EPISODES_READABLE_VERSIONS = (1, 2)
#: the distributions whose versions a summary records (those the numbers depend on)
PACKAGES = ("numpy", "scipy", "opencv-python-headless", "PyWavelets", "pybullet", "pin", "coal", "ompl", "toppra",
            "rosbags", "ray", "matplotlib")
#: the repository this module lives in (``avr_nodes/avr_nodes/experiments`` -> the checkout), when it is one
REPO_ROOT = Path(__file__).resolve().parents[3]
#: git takes this long at most for one query (a hung file system must not hang an experiment)
GIT_TIMEOUT_S = 20.0


class DirtyTreeError(RuntimeError):
    """A run would be written under docs/results from a tree with uncommitted changes."""


@dataclass(frozen=True)
class GitState:
    """The checkout's commit (None: not a git checkout, or git is missing) and its uncommitted paths."""

    commit: str | None
    changed: tuple[str, ...] = ()

    @property
    def dirty(self) -> bool:
        return bool(self.changed)


def _git(args: Sequence[str], root: Path) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=GIT_TIMEOUT_S,
                             check=False)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout if out.returncode == 0 else None


def git_state(root: Path = REPO_ROOT, ignore: Iterable[Path] = ()) -> GitState:
    """The commit of ``root`` and its changed paths (tracked changes and untracked files, as ``git status
    --porcelain`` lists them), leaving out paths under ``ignore`` (e.g. the run's own output folder)."""
    head = _git(["rev-parse", "HEAD"], root)
    if head is None:
        return GitState(None)
    status = _git(["status", "--porcelain", "--untracked-files=normal"], root) or ""
    skip = [Path(p).resolve() for p in ignore]
    changed = []
    for line in status.splitlines():
        path = line[3:].split(" -> ")[-1].strip().strip('"')
        full = (root / path).resolve()
        if not any(full == s or s in full.parents or full in s.parents for s in skip):
            changed.append(path)
    return GitState(head.strip(), tuple(changed))


def _versions(names: Sequence[str]) -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def provenance(out: Path | None = None, argv: Sequence[str] | None = None, root: Path = REPO_ROOT) -> dict[str, Any]:
    """The ``provenance`` entry of a summary: commit, dirty flag and the first changed paths (the run's own ``out``
    folder not counted), package versions, the command line, CPU count, Python and platform."""
    state = git_state(root, ignore=[out] if out is not None else [])
    return {
        "commit": state.commit,
        "dirty": state.dirty if state.commit is not None else None,
        "changed_paths": list(state.changed[:20]),
        "changed_count": len(state.changed),
        "packages": _versions(PACKAGES),
        "argv": list(sys.argv if argv is None else argv),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


def check_results_tree(out: Path, root: Path = REPO_ROOT) -> None:
    """DirtyTreeError when ``out`` lies under ``root/docs/results`` and the tree has uncommitted changes (outside
    ``out`` itself); nothing when ``out`` is elsewhere or ``root`` is not a git checkout."""
    target = Path(out).resolve()
    if not under_results(target, root):
        return
    state = git_state(root, ignore=[target])
    if state.commit is None or not state.dirty:
        return
    shown = ", ".join(state.changed[:3]) + (", ..." if len(state.changed) > 3 else "")
    raise DirtyTreeError(f"--out {out} is under docs/results but the tree has {len(state.changed)} uncommitted "
                         f"change(s) ({shown}): commit them first, so that the run names the commit that made it, "
                         "or write the run elsewhere")


#: what a run's seeds were used for (``experiment --seed-role``; docs/results/README.md, "Tuning and
#: held-out seeds")
SEED_ROLES = ("tuning", "held-out")


class SeedRoleError(ValueError):
    """A run would be written under docs/results without saying whether its seeds tuned settings or
    were held out."""


def under_results(out: Path, root: Path = REPO_ROOT) -> bool:
    """Whether ``out`` is ``root/docs/results`` or lies under it."""
    results = (root / "docs" / "results").resolve()
    target = Path(out).resolve()
    return target == results or results in target.parents


def check_seed_role(out: Path, role: str | None, root: Path = REPO_ROOT) -> None:
    """SeedRoleError when ``out`` lies under ``root/docs/results`` and ``role`` is not one of
    ``SEED_ROLES``: a reported run says whether settings were chosen on its seeds (tuning) or not
    (held-out)."""
    if role is not None and role not in SEED_ROLES:
        raise SeedRoleError(f"--seed-role {role!r} is none of {', '.join(SEED_ROLES)}")
    if role is None and under_results(out, root):
        raise SeedRoleError(f"--out {out} is under docs/results but the run does not say what its "
                            "seeds were for: add --seed-role tuning (settings were chosen on these "
                            "evaluation and training seeds) or --seed-role held-out (seeds never "
                            "used to choose a setting; docs/results/README.md)")


def _array(value: np.ndarray | None, digits: int | None = None) -> Any:
    """``value`` as JSON lists, rounded to ``digits`` (None: exact, as JSON floats read back bit for bit)."""
    if value is None:
        return None
    a = np.asarray(value, dtype=np.float64)
    a = (a if digits is None else np.round(a, digits)).astype(object)
    a[~np.isfinite(a.astype(np.float64))] = None  # JSON has no NaN: null (read back as NaN)
    return a.tolist()


def _record_line(setting: str, rec: EpisodeRecord, threshold: float) -> dict[str, Any]:
    probs = np.asarray(rec.probs)
    certainty = probs.max(axis=1)
    top = probs.argmax(axis=1)
    reached = np.flatnonzero(certainty >= threshold)
    views = int(reached[0]) + 1 if reached.size else None
    return {
        "setting": setting, "class_index": int(rec.class_index), "episode": int(rec.episode),
        "train_seed": None if rec.train_seed is None else int(rec.train_seed),
        "views_to_decision": views,
        "decision": int(top[views - 1]) if views is not None else None,
        "certainty_at_t": _array(certainty, 6), "correct_at_t": [bool(c) for c in top == rec.class_index],
        # exact: the records read back (``--resume``) give the summary of the records written
        "probs": _array(probs), "moves": _array(rec.moves), "pose_error": _array(rec.pose_error),
        "pose_error_true_class": _array(rec.pose_error_true_class),
        "travel_rad": _array(rec.travel_rad), "duration_s": _array(rec.duration_s),
        "seconds": round(float(rec.seconds), 4),
    }


def write_episodes(path: Path, records: Mapping[str, Sequence[EpisodeRecord]], threshold: float,
                   header: Mapping[str, Any]) -> Path:
    """Write the per-episode records (setting name -> its records) atomically as JSON lines: a header line
    (``format_version``, ``kind``, ``certainty_threshold`` and ``header``), then one line an episode."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    head = {"format_version": EPISODES_FORMAT_VERSION, "kind": "avr episodes", "certainty_threshold": float(threshold),
            **dict(header)}
    with tmp.open("w", encoding="utf-8") as fh:
        fh.write(json.dumps(head, allow_nan=False) + "\n")
        for name, recs in records.items():
            for rec in recs:
                fh.write(json.dumps(_record_line(name, rec, threshold), allow_nan=False) + "\n")
    tmp.replace(path)
    return path


def _seed(line: dict[str, Any]) -> int | None:
    """A record's training seed (None: none, or a version 1 record, which has no such field)."""
    value = line.get("train_seed")
    return None if value is None else int(value)


def _optional(value: Any) -> np.ndarray | None:
    return None if value is None else np.array(value, dtype=np.float64)


def read_episodes(path: Path) -> tuple[dict[str, Any], dict[str, list[EpisodeRecord]]]:
    """The header and the records per setting of an ``episodes.jsonl``; ValueError naming the file and the line."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as err:
        raise ValueError(f"cannot read {path}: {err}") from None
    if not lines:
        raise ValueError(f"{path} is empty: not an episodes file")
    try:
        head = json.loads(lines[0])
    except ValueError:
        raise ValueError(f"{path}:1 is not JSON: not an episodes file") from None
    if not isinstance(head, dict) or head.get("format_version") not in EPISODES_READABLE_VERSIONS:
        found = head.get("format_version") if isinstance(head, dict) else None
        readable = ", ".join(map(str, EPISODES_READABLE_VERSIONS))
        raise ValueError(f"{path}: format_version {found} is none of {readable}: written by "
                         "another version of avr")
    out: dict[str, list[EpisodeRecord]] = {}
    for number, line in enumerate(lines[1:], start=2):
        try:
            d = json.loads(line)
            rec = EpisodeRecord(class_index=int(d["class_index"]), episode=int(d["episode"]),
                                probs=np.array(d["probs"], dtype=np.float64), pose_error=_optional(d["pose_error"]),
                                seconds=float(d["seconds"]), moves=_optional(d["moves"]),
                                pose_error_true_class=_optional(d["pose_error_true_class"]),
                                travel_rad=_optional(d["travel_rad"]),
                                duration_s=_optional(d["duration_s"]), train_seed=_seed(d))
        except (ValueError, KeyError, TypeError) as err:
            raise ValueError(f"{path}:{number}: not an episode record ({type(err).__name__}: {err})") from None
        out.setdefault(str(d["setting"]), []).append(rec)
    return head, out
