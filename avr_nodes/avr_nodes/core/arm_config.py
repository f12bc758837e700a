"""The arm configuration file (YAML): which URDF, which joints, where the camera and the turntable are. ROS-free.

One file describes one workcell (``config/arms/panda_turntable.yaml`` is the shipped one; docs/your-arm.md
explains every key): the URDF (a path relative to the file, or ``<python package>://<path inside it>``), the arm's
joint names, joints held still, the tool link and the camera optical frame's mount in it, the arm base in the
workcell frame (origin on the turntable axis at the table top, z up), the turntable joint and the sector of camera
azimuths the arm serves, the hemisphere centre height, the reachability map (elevations and radii), the
trajectory timing (velocity scale of the URDF limits) and the settle tolerance.
"""
from __future__ import annotations

import importlib.util
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

#: the shipped configuration: the Franka Panda and the turntable of avr_sim's scene
DEFAULT_ARM = "panda_turntable"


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


@dataclass(frozen=True)
class ArmConfig:
    """One arm + turntable workcell (see the module docstring)."""

    urdf: Path
    arm_joints: tuple[str, ...]
    tool_link: str
    camera_xyz: tuple[float, float, float]
    camera_rpy_deg: tuple[float, float, float]
    base_xyz: tuple[float, float, float]
    base_yaw_deg: float
    turntable_joint: str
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

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints a trajectory commands: the arm's, then the turntable."""
        return (*self.arm_joints, self.turntable_joint)


def arm_config_file(name_or_path: str | os.PathLike[str]) -> Path:
    """The file of a shipped arm name (``panda_turntable``) or the path itself."""
    text = str(name_or_path)
    if text and os.sep not in text and not text.endswith((".yaml", ".yml")):
        from .scenario import config_dir  # here, not at import: scenario -> training -> episode -> travel -> here

        return config_dir() / "arms" / f"{text}.yaml"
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
    need = ("urdf", "arm_joints", "tool_link", "camera_mount", "base", "turntable", "reach")
    missing = [k for k in need if k not in raw]
    if missing:
        raise ArmConfigError(f"arm configuration {path} lacks {missing} (see docs/your-arm.md)")
    try:
        mount, base, table, reach = raw["camera_mount"], raw["base"], raw["turntable"], raw["reach"]
        joints = tuple(str(j) for j in raw["arm_joints"])
        if not joints or len(set(joints)) != len(joints):
            raise ArmConfigError(f"arm_joints must be unique joint names, got {list(joints)}")
        ik = IKSettings(**{k: type(getattr(IKSettings, k))(v) for k, v in dict(raw.get("ik") or {}).items()})
        return ArmConfig(
            urdf=resolve_urdf(str(raw["urdf"]), path.parent), arm_joints=joints, tool_link=str(raw["tool_link"]),
            camera_xyz=_triple(mount.get("xyz", [0, 0, 0]), "camera_mount.xyz"),
            camera_rpy_deg=_triple(mount.get("rpy_deg", [0, 0, 0]), "camera_mount.rpy_deg"),
            base_xyz=_triple(base.get("xyz", [0, 0, 0]), "base.xyz"), base_yaw_deg=float(base.get("yaw_deg", 0.0)),
            turntable_joint=str(table["joint"]), arm_sector_deg=_pair(table["arm_sector_deg"], "turntable.arm_sector_deg"),
            home_azimuth_deg=float(table["home_azimuth_deg"]), centre_height=float(raw.get("centre_height", 0.0)),
            reach_elevation_deg=_pair(reach["elevation_deg"], "reach.elevation_deg"),
            reach_radius=_pair(reach["radius"], "reach.radius"),
            locked_joints={str(k): float(v) for k, v in dict(raw.get("locked_joints") or {}).items()},
            velocity_scale=float(raw.get("velocity_scale", 0.5)),
            turntable_velocity_rad_s=float(raw.get("turntable_velocity_rad_s", 1.0)),
            settle_tolerance_rad=float(raw.get("settle_tolerance_rad", 0.01)), ik=ik, source=str(path))
    except ArmConfigError:
        raise
    except (AttributeError, KeyError, TypeError, ValueError) as err:
        raise ArmConfigError(f"arm configuration {path}: {type(err).__name__}: {err} (see docs/your-arm.md)") from None
