"""Which cell views an arm reaches: the reachability map of the view hemisphere for one object placement. ROS-free.

A cell view (azimuth a, elevation e, radius r; workcell frame, docs/your-arm.md) puts the camera at
``centre + r (cos e cos a, cos e sin a, sin e)`` looking at the hemisphere centre (``centre_height`` above the
object at the workcell origin). It is *reachable* when the IK of ``core.kinematics`` finds joints inside the URDF's
limits AND the configuration is collision-free in the planning scene (a ``contacts`` function, e.g.
``core.collision.CollisionChecker.contacts``). It is *in collision* when the IK finds joints but every start's
solution touches something (the driver's own search, ``ArmKinematics.solve(contacts=...)``), and the first contact
is kept. A cell counts reachable at some radius of the radii tried (``ReachSettings.radii`` values evenly over the
configuration's ``reach.radius``).

The grid: azimuths ``0, step, ..., 360 - step``; elevations at the centres of a partition of [0, 90] into bands of
``step`` (10 degrees: 5, 15, ..., 85), each cell weighted by its solid angle, so fractions are shares of the
hemisphere's area. The IK is warm-started along a snake through the grid (the previous cell's joints, or the same
cell's at the previous radius); camera positions beyond the chain's length from the first joint are refused
without IK. ``ReachMap.save`` / ``load``: a versioned ``.npz`` (``allow_pickle=False``, written atomically);
``cached_map``: the map below the project cache, keyed by ``config_key`` (the configuration file's parsed
content, the URDF's bytes, the effective configuration, the grid settings and the source of the modules that
decide a map).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from . import progress
from .arm_config import ArmConfig
from .collision import CollisionChecker
from .files import write_npz
from .kinematics import ArmKinematics, IKFailed, look_at, spherical_offset

__all__ = ["IK_FAILS", "IN_COLLISION", "REACHABLE", "REACH_FORMAT_VERSION", "Builder", "Contacts", "ReachMap",
           "ReachSettings", "build_arm", "build_arm_ik_only", "cached_map", "chain_length", "compute_map",
           "config_key", "placed", "reach_kinematics"]

#: the map file's format (``ReachMap.save``); a file of another version is recomputed
REACH_FORMAT_VERSION = 1
#: status of a (cell view, radius): the IK finds no joints inside the limits / reachable / IK found, in collision
IK_FAILS, REACHABLE, IN_COLLISION = 0, 1, 2

#: the contacts of a joint configuration (``[]`` = collision-free), e.g. ``CollisionChecker.contacts``
Contacts = Callable[[np.ndarray], Sequence[str]]


@dataclass(frozen=True)
class ReachSettings:
    """The grid of the map: resolution, radii tried, IK effort. ``restarts`` replaces the configuration's
    ``ik.restarts`` for the map (random IK starts of a failing view; the driver keeps its own)."""

    step_deg: float = 10.0  # azimuth and elevation resolution
    radii: int = 3  # radii tried, evenly over reach.radius (both ends included)
    restarts: int = 2  # random IK starts after the warm start and the mid-range start
    max_iterations: int = 200  # IK iterations per start

    def __post_init__(self) -> None:
        if not (0.5 <= self.step_deg <= 90.0 and 360.0 / self.step_deg == round(360.0 / self.step_deg)):
            raise ValueError(f"reach step_deg must divide 360 and lie in [0.5, 90], got {self.step_deg:g}")
        if not 2 <= self.radii <= 16:
            raise ValueError(f"reach radii must be in [2, 16] (both ends of reach.radius at least), got {self.radii}")
        if not 0 <= self.restarts <= 64:
            raise ValueError(f"reach restarts must be in [0, 64], got {self.restarts}")
        if not 10 <= self.max_iterations <= 10_000:
            raise ValueError(f"reach max_iterations must be in [10, 10000], got {self.max_iterations}")

    def azimuths(self) -> np.ndarray:
        return np.arange(0.0, 360.0 - 1e-9, self.step_deg)

    def elevations(self) -> np.ndarray:
        return np.arange(self.step_deg / 2.0, 90.0 - 1e-9, self.step_deg)

    def radii_of(self, config: ArmConfig) -> np.ndarray:
        return np.linspace(*config.reach_radius, self.radii)


#: the kinematics (built with the map's IK effort) and the contacts function of a configuration
Builder = Callable[[ArmConfig, ReachSettings], tuple[ArmKinematics, Contacts | None]]


def elevation_edges(elevations: np.ndarray) -> np.ndarray:
    """Band edges around the elevation samples: 0, the midpoints, 90."""
    e = np.asarray(elevations, np.float64)
    return np.concatenate([[0.0], (e[1:] + e[:-1]) / 2.0, [90.0]])


def band_area(lo_deg: float, hi_deg: float, azimuth_width_deg: float) -> float:
    """Share of the hemisphere's solid angle in an azimuth width x elevation band."""
    return azimuth_width_deg / 360.0 * float(np.sin(np.radians(hi_deg)) - np.sin(np.radians(lo_deg)))


@dataclass(frozen=True, eq=False)
class ReachMap:
    """Status per (elevation, azimuth, radius): ``IK_FAILS``, ``REACHABLE`` or ``IN_COLLISION``; ``contact``: the
    first contact of a cell whose IK solutions all collide ('' otherwise)."""

    azimuth_deg: np.ndarray  # (A,)
    elevation_deg: np.ndarray  # (E,)
    radius: np.ndarray  # (R,)
    status: np.ndarray  # (E, A, R) int8
    contact: np.ndarray  # (E, A) str
    name: str
    base_xyz: tuple[float, float, float]
    base_yaw_deg: float
    collision_checked: bool
    turntable_sector_deg: tuple[float, float] | None = None  # the arm's sector when the cell has a turntable
    key: str = ""

    @property
    def step_deg(self) -> float:
        return float(360.0 / len(self.azimuth_deg))

    @property
    def reachable(self) -> np.ndarray:
        """(E, A) bool: reachable at some radius."""
        return np.any(self.status == REACHABLE, axis=2)

    @property
    def cells(self) -> np.ndarray:
        """(E, A) status of the cell: reachable at some radius, else in collision at some, else IK fails."""
        out = np.where(np.any(self.status == IN_COLLISION, axis=2), IN_COLLISION, IK_FAILS)
        return np.where(self.reachable, REACHABLE, out).astype(np.int8)

    @property
    def weights(self) -> np.ndarray:
        """(E, A) solid-angle share of each cell (sums to 1 over the hemisphere)."""
        edges = np.radians(elevation_edges(self.elevation_deg))
        rows = (np.sin(edges[1:]) - np.sin(edges[:-1])) / len(self.azimuth_deg)
        return np.repeat(rows[:, None], len(self.azimuth_deg), axis=1)

    def share(self, status: int) -> float:
        """Share of the hemisphere whose cells have ``status``."""
        return float(np.sum(self.weights[self.cells == status]))

    @property
    def fraction(self) -> float:
        """The reachable share of the view hemisphere (cells weighted by solid angle)."""
        return self.share(REACHABLE)

    @property
    def radius_share(self) -> float:
        """The reachable share averaged over the radii tried (1: every cell view at every radius)."""
        return float(np.sum(self.weights[:, :, None] * (self.status == REACHABLE)) / len(self.radius))

    def sector_columns(self, sector_deg: tuple[float, float]) -> np.ndarray:
        """Indices of the azimuth samples inside ``sector_deg`` (may wrap); the one nearest its middle if none."""
        lo, hi = sector_deg
        inside = np.mod(self.azimuth_deg - lo, 360.0) <= (hi - lo) + 1e-9
        if not inside.any():
            mid = np.mod((lo + hi) / 2.0, 360.0)
            inside[int(np.argmin(np.abs((self.azimuth_deg - mid + 180.0) % 360.0 - 180.0)))] = True
        return np.flatnonzero(inside)

    def turntable_rows(self) -> np.ndarray:
        """(E,) bool: elevations at which the arm reaches every cell view of its sector (so, turning the object,
        every object-frame azimuth); all False without a turntable."""
        if self.turntable_sector_deg is None:
            return np.zeros(len(self.elevation_deg), bool)
        return np.all(self.reachable[:, self.sector_columns(self.turntable_sector_deg)], axis=1)

    @property
    def turntable_fraction(self) -> float | None:
        """With a turntable: the reachable share of the object-frame hemisphere; None without one."""
        if self.turntable_sector_deg is None:
            return None
        return float(np.sum(self.weights[self.turntable_rows()]))

    def contact_counts(self) -> list[tuple[str, int]]:
        """The contacts of the in-collision cells, most frequent first."""
        names, counts = np.unique(self.contact[self.cells == IN_COLLISION], return_counts=True)
        order = np.argsort(-counts, kind="stable")
        return [(str(names[i]), int(counts[i])) for i in order if names[i]]

    # ------------------------------------------------------------------ file
    def save(self, path: str | Path) -> Path:
        sector = self.turntable_sector_deg
        return write_npz(path, {
            "format_version": np.array(REACH_FORMAT_VERSION), "key": np.array(self.key),
            "azimuth_deg": self.azimuth_deg, "elevation_deg": self.elevation_deg, "radius": self.radius,
            "status": self.status.astype(np.int8), "contact": self.contact.astype(str), "name": np.array(self.name),
            "base_xyz": np.asarray(self.base_xyz, np.float64), "base_yaw_deg": np.array(self.base_yaw_deg),
            "collision_checked": np.array(self.collision_checked),
            "turntable_sector_deg": np.asarray(sector if sector is not None else [np.nan, np.nan], np.float64),
        }, what="reach map")

    @classmethod
    def load(cls, path: str | Path) -> ReachMap:
        """The map of ``path``; ValueError for another format version or a file that is not a map."""
        try:
            with np.load(path, allow_pickle=False) as z:
                version = int(z["format_version"])
                if version != REACH_FORMAT_VERSION:
                    raise ValueError(f"reach map {path} has format {version}, this code reads "
                                     f"{REACH_FORMAT_VERSION}: delete it (it is recomputed)")
                sector = z["turntable_sector_deg"]
                base = z["base_xyz"]
                return cls(azimuth_deg=z["azimuth_deg"], elevation_deg=z["elevation_deg"], radius=z["radius"],
                           status=z["status"].astype(np.int8), contact=z["contact"].astype(str), name=str(z["name"]),
                           base_xyz=(float(base[0]), float(base[1]), float(base[2])),
                           base_yaw_deg=float(z["base_yaw_deg"]), collision_checked=bool(z["collision_checked"]),
                           turntable_sector_deg=(None if np.isnan(sector).any()
                                                 else (float(sector[0]), float(sector[1]))),
                           key=str(z["key"]))
        except (KeyError, OSError, TypeError, ValueError) as err:
            if isinstance(err, ValueError) and "format" in str(err):
                raise
            raise ValueError(f"{path} is not a reach map ({type(err).__name__}: {err}): delete it") from None


# ---------------------------------------------------------------------- placement
def placed(config: ArmConfig, object_xyz: tuple[float, float, float]) -> ArmConfig:
    """The configuration with the object at ``object_xyz`` of its workcell frame: the base moved by minus that
    (the workcell frame stays on the object), the planning scene's table by minus its z."""
    dx, dy, dz = (float(v) for v in object_xyz)
    bx, by, bz = config.base_xyz
    changes: dict[str, Any] = {"base_xyz": (bx - dx, by - dy, bz - dz)}
    if dz:
        scene = config.planning_scene
        changes["planning_scene"] = dataclasses.replace(scene, table_height=scene.table_height - dz)
    return dataclasses.replace(config, **changes)


def sector_of(config: ArmConfig) -> tuple[float, float] | None:
    """The arm's turntable sector, None for a cell without a turntable."""
    return config.arm_sector_deg if config.has_turntable else None


def config_name(config: ArmConfig) -> str:
    return Path(config.source).stem if config.source else "arm"


# ---------------------------------------------------------------------- computing the map
def chain_length(kin: ArmKinematics) -> float | None:
    """An upper bound of the camera's distance from the first joint's origin (the sum of the distances between
    consecutive joint origins and the camera mount's); None when a joint is not revolute."""
    model = kin.model
    if not all(model.joints[i].shortname().startswith("JointModelR") for i in range(1, model.njoints)):
        return None
    links = sum(float(np.linalg.norm(model.jointPlacements[i].translation)) for i in range(2, model.njoints))
    return links + float(np.linalg.norm(model.frames[kin.camera_frame].placement.translation))


def _snake(n_el: int, n_az: int) -> Iterator[tuple[int, int]]:
    for i in range(n_el):
        for j in (range(n_az) if i % 2 == 0 else range(n_az - 1, -1, -1)):
            yield i, j


def compute_map(kin: ArmKinematics, settings: ReachSettings = ReachSettings(), contacts: Contacts | None = None,
                show_progress: bool = False, key: str = "") -> ReachMap:
    """The reachability map of ``kin``'s arm and placement (see the module docstring). ``kin`` should be built
    with ``ik.restarts = settings.restarts`` (``reach_kinematics``) for the stated effort."""
    cfg = kin.config
    az, el, radii = settings.azimuths(), settings.elevations(), settings.radii_of(cfg)
    status = np.zeros((len(el), len(az), len(radii)), np.int8)
    contact = np.full((len(el), len(az)), "", dtype=object)
    limit = chain_length(kin)
    shoulder = kin.base_position + kin.base_rotation @ np.asarray(kin.model.jointPlacements[1].translation)
    last: list[np.ndarray] = [kin.home_q.copy() for _ in radii]
    cells = _snake(len(el), len(az))
    for i, j in progress.bar(cells, enabled=show_progress, total=len(el) * len(az), desc=f"reach {config_name(cfg)}",
                             unit="view", leave=False):
        prev: np.ndarray | None = None
        for k, r in enumerate(radii):
            eye = kin.centre + spherical_offset(az[j], el[i], r)
            if limit is not None and np.linalg.norm(eye - shoulder) > limit + 1e-3:
                continue  # farther than the chain reaches: IK_FAILS
            rot = look_at(eye, kin.centre)
            try:
                q = kin.solve(eye, rot, prev if prev is not None else last[k])
            except IKFailed:
                continue
            hits = list(contacts(q)) if contacts is not None else []
            if hits:  # the driver's search: every start again, a solution that touches something is none
                try:
                    q, hits = kin.solve(eye, rot, q, contacts=contacts), []
                except IKFailed:
                    pass
            status[i, j, k] = IN_COLLISION if hits else REACHABLE
            if hits and not contact[i, j]:
                contact[i, j] = hits[0]
            last[k] = prev = q
    reachable = np.any(status == REACHABLE, axis=2)
    contact[reachable] = ""
    return ReachMap(azimuth_deg=az, elevation_deg=el, radius=radii, status=status, contact=contact.astype(str),
                    name=config_name(cfg), base_xyz=tuple(float(v) for v in cfg.base_xyz),  # type: ignore[arg-type]
                    base_yaw_deg=float(cfg.base_yaw_deg), collision_checked=contacts is not None,
                    turntable_sector_deg=sector_of(cfg), key=key)


def reach_kinematics(config: ArmConfig, settings: ReachSettings) -> ArmKinematics:
    """The arm's kinematics with the map's IK effort. The map needs a start, not the home pose: a home viewpoint
    the IK cannot reach from this placement is replaced by the one facing the base, then by azimuths 45 and 90
    degrees beside it; IKFailed when none is reached."""
    ik = dataclasses.replace(config.ik, restarts=settings.restarts, max_iterations=settings.max_iterations)
    bx, by, _ = config.base_xyz
    facing = float(np.degrees(np.arctan2(by, bx)))
    homes = [config.home_azimuth_deg] + [facing + d for d in (0.0, 45.0, -45.0, 90.0, -90.0)]
    for home in homes:
        try:
            return ArmKinematics(dataclasses.replace(config, ik=ik, home_azimuth_deg=float(np.mod(home, 360.0))))
        except IKFailed:
            continue
    raise IKFailed(f"{config_name(config)}: the arm reaches neither its home view (azimuth "
                   f"{config.home_azimuth_deg:g} deg) nor the views facing its base (azimuth {facing:.0f} +- 90 deg) "
                   f"at elevation {config.home_elevation_deg:g} deg from the base at {list(config.base_xyz)}: "
                   "move the object nearer the base")


def build_arm(config: ArmConfig, settings: ReachSettings) -> tuple[ArmKinematics, Contacts]:
    """The map's kinematics and the planning scene's contacts (``core.collision``) of ``config``."""
    kin = reach_kinematics(config, settings)
    return kin, CollisionChecker(kin, config.planning_scene).contacts


def build_arm_ik_only(config: ArmConfig, settings: ReachSettings) -> tuple[ArmKinematics, None]:
    """The map's kinematics without collision checks (the IK alone decides)."""
    return reach_kinematics(config, settings), None


# ---------------------------------------------------------------------- cache
def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


#: the modules whose code decides a map (their source is part of the cache key)
DECIDING_MODULES = ("reach.py", "kinematics.py", "collision.py", "planning_scene.py")


def config_key(config: ArmConfig, settings: ReachSettings, collision: bool, extra: dict[str, Any] | None = None) -> str:
    """A hash of what the map depends on: the configuration file's parsed content, the URDF's bytes, the
    effective configuration (a placement changes it), the grid settings, whether collisions are checked and the
    source of the modules that decide it."""
    parsed: Any = None
    if config.source and Path(config.source).is_file():
        parsed = yaml.safe_load(Path(config.source).read_text(encoding="utf-8"))
    effective = {k: v for k, v in dataclasses.asdict(config).items() if k != "source"}
    content = {"format": REACH_FORMAT_VERSION, "file": parsed, "urdf": _file_digest(Path(config.urdf)),
               "config": effective, "settings": dataclasses.asdict(settings), "collision": collision,
               "extra": extra or {}, "code": [_file_digest(Path(__file__).with_name(n)) for n in DECIDING_MODULES]}
    return hashlib.sha256(json.dumps(content, sort_keys=True, default=str).encode()).hexdigest()


def cache_path(cache_dir: Path, name: str, key: str) -> Path:
    return Path(cache_dir) / "reach" / f"{name}-{key[:16]}.npz"


def cached_map(config: ArmConfig, settings: ReachSettings, cache_dir: Path | None,
               build: Builder, collision: bool, show_progress: bool = False) -> tuple[ReachMap, bool]:
    """The map of ``config`` from the cache (``<cache_dir>/reach/<name>-<key>.npz``), else computed and stored;
    ``build`` makes the kinematics and the contacts function (``collision``: whether it checks collisions, part
    of the key). Returns the map and whether the cache was hit. ``cache_dir`` None: computed, not stored."""
    key = config_key(config, settings, collision)
    path = cache_path(cache_dir, config_name(config), key) if cache_dir is not None else None
    if path is not None and path.is_file():
        try:
            m = ReachMap.load(path)
            if m.key == key:
                return m, True
        except ValueError:
            pass
    kin, contacts = build(config, settings)
    m = compute_map(kin, settings, contacts, show_progress=show_progress, key=key)
    if path is not None:
        m.save(path)
    return m, False
