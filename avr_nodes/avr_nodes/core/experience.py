"""Experience base of reinforcement-learning triples (paper 5.1): state s_t, action a_t, Q = R_t (Eq. 19).

A state is the belief (particle set) at step t before the move a_t; Q is the return observed after it
within the training episode. All states of one base have the same number of particles M.

File format (``.npz``, ``allow_pickle=False``): ``format_version``, ``config`` (a JSON object: the
model checksum, reward, gamma, ... -- whatever the trainer records), ``class_names``, ``dims``,
``elevation_range``, ``classes`` (N, M) int16, ``poses`` (N, M, D) float32, ``weights`` (N, M)
float32, ``actions`` (N, D), ``q`` (N,), ``episode`` (N,), ``step`` (N,), and, in bases trained on an arm
``travel_rad`` (N,): the joint-space travel of each stored move a_t (rad, ``core.travel``), which
a travel-aware policy takes out of Q (``policy.kernel_q``). The gridded densities and the Monte Carlo samples
of the distance backends are derived on load (:meth:`prepared`), not stored.
"""
from __future__ import annotations

import json
import logging
import os
import zipfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar, cast

import numpy as np

from .files import write_npz
from .types import Belief, PoseSpace

FORMAT_VERSION = 1

_Derived = TypeVar("_Derived")

log = logging.getLogger(__name__)


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """Eq. 19 within one episode: ``R_t = sum_n gamma^n r_{t+n+1}``; ``rewards[t]`` is r_{t+1}.

    Returns R_0 .. R_{T-1}, one per executed action.
    """
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must lie in [0, 1], got {gamma}")
    r = np.asarray(rewards, dtype=np.float64).reshape(-1)
    out = np.zeros_like(r)
    acc = 0.0
    for t in range(r.size - 1, -1, -1):
        acc = r[t] + gamma * acc
        out[t] = acc
    return out


@dataclass
class ExperienceBase:
    """The stored (state, action, Q) triples and the configuration they were trained with."""

    class_names: tuple[str, ...]
    space: PoseSpace
    classes: np.ndarray  # (N, M) int
    poses: np.ndarray  # (N, M, D)
    weights: np.ndarray  # (N, M)
    actions: np.ndarray  # (N, D)
    q: np.ndarray  # (N,)
    episode: np.ndarray  # (N,)
    step: np.ndarray  # (N,)
    config: dict[str, Any] = field(default_factory=dict)
    travel: np.ndarray | None = None  # (N,) rad: each stored move's joint-space travel (None: not recorded)
    _prepared: dict[tuple[object, ...], object] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.class_names = tuple(self.class_names)
        n = int(np.asarray(self.q).shape[0])
        d = self.space.dims
        self.classes = np.asarray(self.classes, dtype=np.int64).reshape(n, -1)
        m = self.classes.shape[1] if n else 0
        self.poses = np.asarray(self.poses, dtype=np.float64).reshape(n, m, d)
        self.weights = np.asarray(self.weights, dtype=np.float64).reshape(n, m)
        self.actions = np.asarray(self.actions, dtype=np.float64).reshape(n, d)
        self.q = np.asarray(self.q, dtype=np.float64).reshape(n)
        self.episode = np.asarray(self.episode, dtype=np.int64).reshape(n)
        self.step = np.asarray(self.step, dtype=np.int64).reshape(n)
        if not np.all(np.isfinite(self.q)):
            raise ValueError("experience base Q values must be finite")
        if self.travel is not None:
            self.travel = np.asarray(self.travel, dtype=np.float64).reshape(n)
            if not np.all(np.isfinite(self.travel) & (self.travel >= 0)):
                raise ValueError("experience base travel values must be finite and >= 0 (radians of joint travel)")

    @classmethod
    def from_triples(cls, beliefs: list[Belief], actions: np.ndarray, q: np.ndarray,
                     episode: np.ndarray | None = None, step: np.ndarray | None = None,
                     config: Mapping[str, Any] | None = None, travel: np.ndarray | None = None) -> ExperienceBase:
        if not beliefs:
            raise ValueError("an experience base needs at least one (state, action, Q) triple")
        sizes = {b.size for b in beliefs}
        if len(sizes) != 1:
            raise ValueError(f"all stored states must have the same number of particles, got sizes {sorted(sizes)}")
        first = beliefs[0]
        n = len(beliefs)
        return cls(first.class_names, first.space, np.stack([b.classes for b in beliefs]),
                   np.stack([b.poses for b in beliefs]), np.stack([b.weights for b in beliefs]),
                   np.asarray(actions), np.asarray(q),
                   np.zeros(n, dtype=np.int64) if episode is None else np.asarray(episode),
                   np.arange(n) if step is None else np.asarray(step), dict(config or {}),
                   None if travel is None else np.asarray(travel, dtype=np.float64))

    @property
    def size(self) -> int:
        return int(self.q.shape[0])

    @property
    def n_particles(self) -> int:
        return int(self.classes.shape[1])

    def belief(self, i: int) -> Belief:
        return Belief(self.class_names, self.classes[i], self.poses[i], self.weights[i], self.space)

    def beliefs(self) -> list[Belief]:
        return [self.belief(i) for i in range(self.size)]

    def prepared(self, key: tuple[object, ...], build: Callable[[ExperienceBase], _Derived]) -> _Derived:
        """Cache of derived data (gridded densities and spectra, MC samples) keyed by backend settings."""
        if key not in self._prepared:
            self._prepared[key] = build(self)
        return cast(_Derived, self._prepared[key])

    # ---------------------------------------------------------------------------------------- files

    def save(self, path: str | os.PathLike) -> Path:
        """Write the base as a versioned ``.npz`` (atomically: :func:`atomic_savez`)."""
        return atomic_savez(
            path,
            format_version=np.array(FORMAT_VERSION),
            config=np.array(json.dumps(self.config, sort_keys=True)),
            class_names=np.array(self.class_names, dtype=str),
            dims=np.array(self.space.dims),
            elevation_range=np.array(self.space.elevation_range, dtype=np.float64),
            classes=self.classes.astype(np.int16),
            poses=self.poses.astype(np.float32),
            weights=self.weights.astype(np.float32),
            actions=self.actions,
            q=self.q,
            episode=self.episode,
            step=self.step,
            **({} if self.travel is None else {"travel_rad": self.travel}),
        )

    @classmethod
    def load(cls, path: str | os.PathLike, expected_config: Mapping[str, Any] | None = None) -> ExperienceBase:
        """Read a base; refuse it (ValueError naming the file and the difference) when its format version
        or any entry of ``expected_config`` differs from what it was built with."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"experience base file {path} does not exist (train one first)")
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:  # truncated, corrupt, not an .npz
            raise ValueError(f"{path} is not a readable experience base .npz ({type(exc).__name__}: {exc}); "
                             "delete it to retrain, or pass another file") from exc
        version = int(data.get("format_version", -1))
        if version != FORMAT_VERSION:
            raise ValueError(f"{path}: experience base format_version {version} is not supported "
                             f"(expected {FORMAT_VERSION}); retrain it")
        missing = [k for k in _ARRAYS if k not in data]
        if missing:
            raise ValueError(f"{path}: experience base lacks the array(s) {missing}: delete it to retrain, or pass "
                             "another file")
        try:
            config = json.loads(str(data["config"]))
        except ValueError as exc:
            raise ValueError(f"{path}: experience base array 'config' is not JSON ({exc}): delete it to retrain") from exc
        if expected_config is not None:
            diffs = config_differences(config, expected_config)
            if diffs:
                raise ValueError(f"{path}: experience base does not match the requested configuration ("
                                 + "; ".join(diffs) + "); retrain it or point to the matching file")
        problem = _content_problem(data, config)
        if problem is not None:
            raise ValueError(f"{path}: experience base {problem}; the file is damaged or was edited: delete it to "
                             "retrain, or pass another file")
        er = data["elevation_range"]
        space = PoseSpace(int(data["dims"]), (float(er[0]), float(er[1])))
        base = cls(tuple(str(s) for s in data["class_names"]), space, data["classes"], data["poses"],
                   data["weights"], data["actions"], data["q"], data["episode"], data["step"], config,
                   data.get("travel_rad"))
        # float32 storage: renormalise the weights of each state.
        base.weights = base.weights / base.weights.sum(axis=1, keepdims=True)
        log.info("loaded experience base %s: %d triples, %d particles per state", path, base.size, base.n_particles)
        return base


#: recorded settings whose absence means this value (bases written before the key existed; a configuration may
#: leave them out at their default): compared like the others, so bases of two values never mix
CONFIG_DEFAULTS: dict[str, Any] = {"train_returns": "t_max", "terminal_goal_reward": 0.0, "view_limits": None}


def config_differences(have: Mapping[str, Any], want: Mapping[str, Any], have_name: str = "file",
                       want_name: str = "expected") -> list[str]:
    """``"key: file has X, expected Y"`` for every key of ``want`` (and of ``CONFIG_DEFAULTS``) whose value in
    ``have`` differs; a key missing from either side counts as its ``CONFIG_DEFAULTS`` value, else as missing."""
    have_j = json.loads(json.dumps(dict(have), sort_keys=True))
    want_j = json.loads(json.dumps(dict(want), sort_keys=True))
    out = []
    for k in sorted(set(want_j) | set(CONFIG_DEFAULTS)):
        a = have_j.get(k, CONFIG_DEFAULTS.get(k, "<missing>"))
        b = want_j.get(k, CONFIG_DEFAULTS.get(k, "<missing>"))
        if a != b:
            out.append(f"{k}: {have_name} has {a!r}, {want_name} {b!r}")
    return out


_ARRAYS = ("config", "class_names", "dims", "elevation_range", "classes", "poses", "weights", "actions", "q",
           "episode", "step")


def _content_problem(data: Mapping[str, np.ndarray], config: Mapping[str, Any]) -> str | None:
    """What is wrong with a loaded base's arrays (None: nothing), naming the array: shapes against each other
    and the recorded settings (``n_particles``), finite numbers, class indices in range, non-negative weights
    with a positive sum per state."""
    dims = data["dims"]
    if dims.shape != () or int(dims) not in (1, 2):
        return f"array 'dims' must be 1 or 2, got {dims.tolist()}"
    d = int(dims)
    er = data["elevation_range"]
    if er.shape != (2,) or not np.all(np.isfinite(er)) or not er[0] < er[1]:
        return f"array 'elevation_range' must be two finite increasing degrees, got {er.tolist()}"
    k = int(data["class_names"].size)
    if k == 0:
        return "array 'class_names' is empty"
    q = data["q"]
    if q.ndim != 1 or q.size == 0:
        return f"array 'q' must be a non-empty 1-D array, got shape {q.shape}"
    n = int(q.size)
    classes = data["classes"]
    m = int(classes.shape[1]) if classes.ndim == 2 else -1
    want = {"classes": (n, m), "poses": (n, m, d), "weights": (n, m), "actions": (n, d), "episode": (n,),
            "step": (n,)}
    for key, shape in want.items():
        if data[key].shape != shape or m <= 0:
            return f"array '{key}' has shape {data[key].shape}, expected {shape} ({n} triples, {d}-D poses)"
    recorded = config.get("n_particles")
    if isinstance(recorded, int) and recorded != m:
        return f"array 'classes' has {m} particles per state, the recorded settings (config) have {recorded}"
    if "travel_rad" in data:
        if data["travel_rad"].shape != (n,):
            return f"array 'travel_rad' has shape {data['travel_rad'].shape}, expected {(n,)} ({n} triples)"
        if np.any(data["travel_rad"] < 0):
            return "array 'travel_rad' holds a negative travel"
    for key in ("poses", "weights", "actions", "q", *(["travel_rad"] if "travel_rad" in data else [])):
        if not np.all(np.isfinite(data[key])):
            bad = np.argwhere(~np.isfinite(data[key]))[0]
            return f"array '{key}' holds a non-finite value at index {tuple(int(i) for i in bad)}"
    if classes.min() < 0 or classes.max() >= k:
        return f"array 'classes' holds indices in [{classes.min()}, {classes.max()}], expected [0, {k})"
    w = data["weights"]
    if np.any(w < 0) or np.any(w.sum(axis=1) <= 0):
        return "array 'weights' holds negative weights or a state whose weights sum to 0"
    return None


def atomic_savez(path: str | os.PathLike, **arrays: np.ndarray) -> Path:
    """``np.savez_compressed`` to ``path`` atomically (:func:`avr_nodes.core.files.write_npz`: a temporary file in
    the same directory, unique per process, then ``os.replace``; removed when anything fails, so ``path`` holds
    either its old contents or the complete new ones; an ``OSError`` becomes ``FileWriteError`` naming the base)."""
    return write_npz(path, arrays, what="experience base", compressed=True,
                     tmp_name=lambda p: p.with_name(f".{p.name}.{os.getpid()}.tmp.npz"))


def next_version_path(path: str | os.PathLike) -> Path:
    """The first free ``<stem>.train-NNN.npz`` beside ``path`` (NNN from 001): where a training run writes a new
    experience base instead of replacing ``path`` (the base recognize runs load)."""
    path = Path(path)
    stem = path.name[:-4] if path.name.endswith(".npz") else path.name
    for n in range(1, 100000):
        candidate = path.with_name(f"{stem}.train-{n:03d}.npz")
        if not candidate.exists():
            return candidate
    raise FileExistsError(f"no free versioned name beside {path} (.train-001 .. .train-99999 all exist); "
                          "delete old training runs")
