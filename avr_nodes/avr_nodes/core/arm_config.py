"""The arm configuration file (YAML): which URDF, which joints, where the camera (and a turntable) are. ROS-free.

One file describes one workcell (``config/arms/panda_turntable.yaml``: a Panda beside a turntable;
``config/arms/iiwa_fixed.yaml``: a KUKA iiwa without one; docs/your-arm.md explains every key): the URDF (a path
relative to the file, or ``<python package>://<path inside it>``), the arm's joint names, joints held still, the
tool link and the camera optical frame's mount in it, the arm base in the workcell frame (origin on the object's
vertical axis at the table top, z up), the hemisphere centre height, the reachability map (elevations, radii and,
without a turntable, the workcell azimuth sectors the arm reaches: ``ArmConfig.view_limits``), the trajectory
timing (velocity scale of the URDF limits), the settle tolerance, the planning scene (``planning_scene:``, the
obstacles every move is checked against, ``core.planning_scene``) and the motion planner's settings (``motion:``).

The turntable (``turntable:``) is optional: with one, the arm serves a sector of camera azimuths and the turntable
turns the object for the rest (every view is reachable); without one, the views are those the arm reaches.
"""
from __future__ import annotations

import importlib.util
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .locations import arms_dir
from .planning_scene import MotionSettings, PlanningSceneConfig
from .views import ViewLimits

#: the shipped configuration: the Franka Panda and the turntable of the simulation package's scene
DEFAULT_ARM = "panda_turntable"
#: the camera's elevation at an arm's home configuration (inside the reachability map's elevations)
HOME_ELEVATION_DEG = 45.0


class ArmConfigError(ValueError):
    """The arm configuration file is missing, unreadable or inconsistent."""


@dataclass(frozen=True)
class IKSettings:
    """Damped least squares (``kinematics.ArmKinematics.solve``): acceptance tolerances, damping, multi-start."""

    position_tol: float = 0.01  # m
    angle_tol_deg: float = 1.0
    damping: float = 0.05
    restarts: int = 24
    seed: int = 0
    max_iterations: int = 200
    converge_position: float = 1e-6  # m: iterate until this close (tighter than acceptance)
    converge_angle_deg: float = 1e-4
    fallback_views: int = 12  # views tried, nearest first, when the target is not reachable (ArmKinematics.reach)
    fallback_step_deg: float = 5.0  # their grid on the sphere, degrees
    home_start_rad: tuple[float, ...] = ()  # the first IK start of the home configuration (arm joints; () = none)


@dataclass(frozen=True)
class ArmConfig:
    """One workcell: an arm, with or without a turntable (see the module docstring).

    ``turntable_joint`` None: no turntable; ``arm_sector_deg`` is then unused and ``reach_azimuth_deg`` lists the
    workcell azimuth sectors the arm reaches (() = all). ``home_azimuth_deg``: the camera's workcell azimuth at the
    home configuration (at ``HOME_ELEVATION_DEG`` clipped into ``reach_elevation_deg``)."""

    urdf: Path
    arm_joints: tuple[str, ...]
    tool_link: str
    camera_xyz: tuple[float, float, float]
    camera_rpy_deg: tuple[float, float, float]
    base_xyz: tuple[float, float, float]
    base_yaw_deg: float
    turntable_joint: str | None
    arm_sector_deg: tuple[float, float]
    home_azimuth_deg: float
    centre_height: float
    reach_elevation_deg: tuple[float, float]
    reach_radius: tuple[float, float]
    locked_joints: dict[str, float] = field(default_factory=dict)
    velocity_scale: float = 0.5
    turntable_velocity_rad_s: float = 1.0
    settle_tolerance_rad: float = 0.01
    ik: IKSettings = IKSettings()
    source: str = ""
    reach_azimuth_deg: tuple[tuple[float, float], ...] = ()
    planning_scene: PlanningSceneConfig = field(default_factory=PlanningSceneConfig)
    motion: MotionSettings = field(default_factory=MotionSettings)

    @property
    def has_turntable(self) -> bool:
        return self.turntable_joint is not None

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints a trajectory commands: the arm's, then the turntable (if there is one)."""
        return (*self.arm_joints, self.turntable_joint) if self.turntable_joint is not None else self.arm_joints

    @property
    def home_elevation_deg(self) -> float:
        return float(np.clip(HOME_ELEVATION_DEG, *self.reach_elevation_deg))

    def view_limits(self) -> ViewLimits:
        """The workcell views the arm may visit: all with a turntable (the turntable turns the object to the arm;
        the reachability map's elevations and radii are the nearest-view rule of ``ArmKinematics.reach``);
        without one, ``reach.azimuth_deg`` x ``reach.elevation_deg``."""
        if self.has_turntable:
            return ViewLimits()
        try:
            return ViewLimits.from_settings([list(s) for s in self.reach_azimuth_deg], list(self.reach_elevation_deg))
        except ValueError as err:
            raise ArmConfigError(f"arm configuration {self.source}: reach.azimuth_deg / reach.elevation_deg: "
                                 f"{err}") from None


def arm_config_file(name_or_path: str | os.PathLike[str]) -> Path:
    """The file of a shipped arm name (``panda_turntable``, ``iiwa_fixed``) or the path itself."""
    text = str(name_or_path)
    if text and os.sep not in text and not text.endswith((".yaml", ".yml")):
        return arms_dir() / f"{text}.yaml"
    return Path(text)


def resolve_urdf(text: str, base: Path) -> Path:
    """``pkg://path`` -> the file inside the installed Python package ``pkg`` (found without importing it);
    a relative path -> relative to ``base`` (the configuration file's folder)."""
    if "://" in text:
        package, _, rel = text.partition("://")
        spec = importlib.util.find_spec(package)
        if spec is None or not spec.submodule_search_locations:
            raise ArmConfigError(f"urdf {text!r}: Python package {package!r} is not installed")
        path = Path(list(spec.submodule_search_locations)[0]) / rel
    else:
        path = Path(text) if Path(text).is_absolute() else base / text
    if not path.is_file():
        raise ArmConfigError(f"urdf {text!r}: no file at {path}")
    return path


def _pair(raw: Any, key: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in raw)
    except (TypeError, ValueError):
        raise ArmConfigError(f"{key} must be two numbers [low, high], got {raw!r}") from None
    if not lo < hi:
        raise ArmConfigError(f"{key} must be [low, high] with low < high, got {raw!r}")
    return lo, hi


def _triple(raw: Any, key: str) -> tuple[float, float, float]:
    try:
        x, y, z = (float(v) for v in raw)
    except (TypeError, ValueError):
        raise ArmConfigError(f"{key} must be three numbers, got {raw!r}") from None
    return x, y, z


def _sectors(raw: Any, key: str) -> tuple[tuple[float, float], ...]:
    """Workcell azimuth sectors ``[[lo, hi], ...]`` (degrees, lo < hi, hi - lo <= 360; may pass 360, e.g.
    [300, 420]); [] or absent = every azimuth."""
    if raw is None:
        return ()
    if not isinstance(raw, (list, tuple)):
        raise ArmConfigError(f"{key} must be a list of [low, high] sectors in degrees, got {raw!r}")
    out = []
    for i, item in enumerate(raw):
        lo, hi = _pair(item, f"{key}[{i}]")
        if hi - lo > 360.0:
            raise ArmConfigError(f"{key}[{i}] = {list(item)} spans more than 360 degrees")
        out.append((lo, hi))
    return tuple(out)


def _ik_settings(raw: Any, n_joints: int) -> IKSettings:
    """The ``ik:`` mapping (scalars as their defaults' types; ``home_start_rad`` one angle per arm joint)."""
    values: dict[str, Any] = {}
    for k, v in dict(raw or {}).items():
        if k == "home_start_rad":
            start = tuple(float(x) for x in v)
            if start and len(start) != n_joints:
                raise ArmConfigError(f"ik.home_start_rad must hold one angle per arm joint ({n_joints}), got {list(v)}")
            values[k] = start
        else:
            values[k] = type(getattr(IKSettings, k))(v)
    return IKSettings(**values)


def _home_of(sectors: tuple[tuple[float, float], ...]) -> float:
    """The middle of the widest sector (0 without sectors)."""
    if not sectors:
        return 0.0
    lo, hi = max(sectors, key=lambda s: s[1] - s[0])
    return float(np.mod((lo + hi) / 2.0, 360.0))


def load_arm_config(name_or_path: str | os.PathLike[str] = DEFAULT_ARM) -> ArmConfig:
    """Read and check an arm configuration file; ArmConfigError names the bad key."""
    path = arm_config_file(name_or_path)
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise ArmConfigError(f"cannot read the arm configuration {path}: {err}") from None
    except yaml.YAMLError as err:
        raise ArmConfigError(f"arm configuration {path} is not valid YAML: {err}") from None
    if not isinstance(raw, dict):
        raise ArmConfigError(f"arm configuration {path} must be a mapping of keys, got {type(raw).__name__}")
    need = ("urdf", "arm_joints", "tool_link", "camera_mount", "base", "reach")
    missing = [k for k in need if k not in raw]
    if missing:
        raise ArmConfigError(f"arm configuration {path} lacks {missing} (see docs/your-arm.md)")
    try:
        mount, base, reach = raw["camera_mount"], raw["base"], raw["reach"]
        table = raw.get("turntable")
        joints = tuple(str(j) for j in raw["arm_joints"])
        if not joints or len(set(joints)) != len(joints):
            raise ArmConfigError(f"arm_joints must be unique joint names, got {list(joints)}")
        ik = _ik_settings(raw.get("ik"), len(joints))
        sectors = _sectors(reach.get("azimuth_deg"), "reach.azimuth_deg")
        if table is not None:
            if sectors:
                raise ArmConfigError(f"arm configuration {path}: reach.azimuth_deg is for an arm without a turntable "
                                     "(the turntable serves every azimuth: use turntable.arm_sector_deg)")
            if "home_azimuth_deg" in reach:
                raise ArmConfigError(f"arm configuration {path}: reach.home_azimuth_deg is for an arm without a "
                                     "turntable; use turntable.home_azimuth_deg")
            turntable: str | None = str(table["joint"])
            arm_sector = _pair(table["arm_sector_deg"], "turntable.arm_sector_deg")
            home = float(table["home_azimuth_deg"])
        else:
            turntable, arm_sector = None, (0.0, 360.0)
            home = float(reach["home_azimuth_deg"]) if "home_azimuth_deg" in reach else _home_of(sectors)
        velocity_scale = float(raw.get("velocity_scale", 0.5))
        motion_raw = raw.get("motion")
        if isinstance(motion_raw, dict) and "velocity_scale" not in motion_raw:  # one knob: the timing's
            motion_raw = {**motion_raw, "velocity_scale": velocity_scale}
        elif motion_raw is None:
            motion_raw = {"velocity_scale": velocity_scale}
        try:
            scene = PlanningSceneConfig.from_mapping(raw.get("planning_scene"), str(path))
            motion = MotionSettings.from_mapping(motion_raw, str(path))
        except ValueError as err:
            raise ArmConfigError(str(err)) from None
        config = ArmConfig(
            urdf=resolve_urdf(str(raw["urdf"]), path.parent), arm_joints=joints, tool_link=str(raw["tool_link"]),
            camera_xyz=_triple(mount.get("xyz", [0, 0, 0]), "camera_mount.xyz"),
            camera_rpy_deg=_triple(mount.get("rpy_deg", [0, 0, 0]), "camera_mount.rpy_deg"),
            base_xyz=_triple(base.get("xyz", [0, 0, 0]), "base.xyz"), base_yaw_deg=float(base.get("yaw_deg", 0.0)),
            turntable_joint=turntable, arm_sector_deg=arm_sector,
            home_azimuth_deg=home, centre_height=float(raw.get("centre_height", 0.0)),
            reach_elevation_deg=_pair(reach["elevation_deg"], "reach.elevation_deg"),
            reach_radius=_pair(reach["radius"], "reach.radius"),
            locked_joints={str(k): float(v) for k, v in dict(raw.get("locked_joints") or {}).items()},
            velocity_scale=velocity_scale,
            turntable_velocity_rad_s=float(raw.get("turntable_velocity_rad_s", 1.0)),
            settle_tolerance_rad=float(raw.get("settle_tolerance_rad", 0.01)), ik=ik, source=str(path),
            reach_azimuth_deg=sectors, planning_scene=scene, motion=motion)
    except ArmConfigError:
        raise
    except (AttributeError, KeyError, TypeError, ValueError) as err:
        raise ArmConfigError(f"arm configuration {path}: {type(err).__name__}: {err} (see docs/your-arm.md)") from None
    if turntable is None:
        config.view_limits()  # the sectors and the band as ViewLimits takes them (ArmConfigError names the keys)
        if sectors and not bool(config.view_limits().contains(np.array([[home, config.home_elevation_deg]]))[0]):
            raise ArmConfigError(f"arm configuration {path}: reach.home_azimuth_deg {home:g} is outside "
                                 f"reach.azimuth_deg {[list(s) for s in sectors]}")
    return config
