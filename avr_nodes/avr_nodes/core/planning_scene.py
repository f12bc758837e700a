"""The planning scene and the motion settings of an arm configuration (its ``planning_scene:`` and ``motion:``
mappings). ROS-free; plain data, checked when read.

The scene is in the workcell frame (origin on the object's vertical axis at the table top, z up): the table plane
``z = table_height`` (links must stay ``table_margin`` above it), a cylinder around the object at the origin
(``object_radius`` and ``object_height`` above the table, both grown by ``object_margin``), named fixed obstacles
(boxes, spheres, cylinders) and a box for the camera housing behind the optical frame. ``core.collision`` builds
the collision bodies from it; ``core.motion`` plans and times the moves with :class:`MotionSettings`.

Keys (all optional)::

    planning_scene:
      table_height: 0.0           # m, workcell z of the table top
      table_margin: 0.01          # m, clearance kept above the table
      object_radius: 0.1          # m, the object body: a cylinder on the table at the origin
      object_height: 0.25         # m, above the table
      object_margin: 0.03         # m, added to its radius and height
      obstacles:                  # fixed bodies, workcell frame, centre xyz, rotation rpy_deg (x, y, z)
        - {name: post, shape: box, size: [0.1, 0.1, 0.6], xyz: [0.3, 0.3, 0.3]}
        - {name: lamp, shape: sphere, radius: 0.08, xyz: [0.0, -0.4, 0.5]}
        - {name: pipe, shape: cylinder, radius: 0.03, length: 0.8, xyz: [0.4, 0.0, 0.4], rpy_deg: [90, 0, 0]}
      camera_box: [0.06, 0.06, 0.05]   # m, the housing (x, y along the image, z behind the lens); 0 = none
      self_collision: true        # check the arm against itself (links joined by a joint never)
      disabled_pairs: [[panda_link5, panda_hand]]   # body pairs never checked (links, table, object, camera, ...)
      check_step_rad: 0.02        # largest joint step between two collision checks along a path
    motion:
      velocity_scale: 0.5         # of the URDF's joint velocity limits
      max_velocity_rad_s: 0.0     # cap on every joint after scaling (0: none)
      acceleration_rad_s2: 2.0    # one value for every joint, or one per arm joint
      planning_time_s: 1.0        # RRT-Connect's budget when the straight path is blocked
      planner_range_rad: 0.0      # RRT-Connect's largest tree step (0: OMPL's default)
      seed: 0                     # the planner's random stream (same seed, same plan)
      simplify_steps: 100         # shortcut attempts on the planned path (0: keep it as planned)
      interpolation: linear       # linear: stop at every waypoint (exactly the checked path); spline: through them
      samples: 50                 # trajectory points (plus one at every waypoint)
      gridpoints: 50              # toppra's grid per segment
      limit_tolerance_rad: 0.001  # a start or goal this far outside a joint limit is taken as on it
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

#: names the scene gives its own bodies (an obstacle may not take one)
TABLE, OBJECT, CAMERA = "table", "object", "camera"
SHAPES = ("box", "sphere", "cylinder")
_SHAPE_KEYS = {"box": ("size",), "sphere": ("radius",), "cylinder": ("radius", "length")}
INTERPOLATIONS = ("linear", "spline")


class PlanningSceneError(ValueError):
    """A ``planning_scene:`` or ``motion:`` key of an arm configuration is unknown or has a bad value."""


def _fail(source: str, key: str, want: str, got: Any) -> PlanningSceneError:
    return PlanningSceneError(f"{source}: {key} must be {want}, got {got!r} (see docs/your-arm.md)")


def _number(raw: Any, source: str, key: str, ok: Callable[[float], bool] = lambda v: True,
            want: str = "a number") -> float:
    if isinstance(raw, bool):
        raise _fail(source, key, want, raw)
    try:
        value = float(raw)
    except (TypeError, ValueError):
        raise _fail(source, key, want, raw) from None
    if not math.isfinite(value) or not ok(value):
        raise _fail(source, key, want, raw)
    return value


def _integer(raw: Any, source: str, key: str, lo: int, want: str) -> int:
    if isinstance(raw, bool) or not isinstance(raw, int) or raw < lo:
        raise _fail(source, key, want, raw)
    return int(raw)


def _numbers(raw: Any, n: int, source: str, key: str, ok: Callable[[float], bool] = lambda v: True,
             want: str = "") -> tuple[float, ...]:
    want = want or f"{n} numbers"
    if not isinstance(raw, list | tuple) or len(raw) != n:
        raise _fail(source, key, want, raw)
    return tuple(_number(v, source, key, ok, want) for v in raw)


def _mapping(raw: Any, source: str, key: str, known: tuple[str, ...]) -> dict[str, Any]:
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise _fail(source, key, "a mapping of keys", raw)
    unknown = sorted(str(k) for k in raw if k not in known)
    if unknown:
        raise PlanningSceneError(f"{source}: unknown key(s) {', '.join(f'{key}.{k}' for k in unknown)}; known: "
                                 f"{', '.join(known)} (see docs/your-arm.md)")
    return dict(raw)


@dataclass(frozen=True)
class Obstacle:
    """A fixed body in the workcell frame: ``size`` is (x, y, z) for a box, (radius,) for a sphere and
    (radius, length along its z axis) for a cylinder; ``xyz`` its centre, ``rpy_deg`` its rotation."""

    name: str
    shape: str
    size: tuple[float, ...]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @classmethod
    def from_mapping(cls, raw: Any, source: str, key: str) -> Obstacle:
        if not isinstance(raw, dict):
            raise _fail(source, key, "a mapping {name, shape, ...}", raw)
        shape = raw.get("shape")
        if shape not in SHAPES:
            raise _fail(source, f"{key}.shape", f"one of {', '.join(SHAPES)}", shape)
        extra = _SHAPE_KEYS[str(shape)]
        data = _mapping(raw, source, key, ("name", "shape", *extra, "xyz", "rpy_deg"))
        name = data.get("name")
        if not isinstance(name, str) or not name.strip():
            raise _fail(source, f"{key}.name", "a non-empty name", name)
        missing = [k for k in extra if k not in data]
        if missing:
            raise PlanningSceneError(f"{source}: {key} ({name}) lacks {', '.join(f'{key}.{k}' for k in missing)} "
                                     f"(a {shape} needs {', '.join(extra)})")
        positive = "positive lengths in m"
        if shape == "box":
            size = _numbers(data["size"], 3, source, f"{key}.size", lambda v: v > 0, f"3 {positive} [x, y, z]")
        else:
            size = tuple(_number(data[k], source, f"{key}.{k}", lambda v: v > 0, "a positive length in m")
                         for k in extra)
        xyz = _numbers(data.get("xyz", [0.0, 0.0, 0.0]), 3, source, f"{key}.xyz")
        rpy = _numbers(data.get("rpy_deg", [0.0, 0.0, 0.0]), 3, source, f"{key}.rpy_deg")
        return cls(name.strip(), str(shape), size, (xyz[0], xyz[1], xyz[2]), (rpy[0], rpy[1], rpy[2]))


@dataclass(frozen=True)
class PlanningSceneConfig:
    """What the arm must not touch, and how finely a path is checked (the module docstring lists the keys)."""

    table_height: float = 0.0
    table_margin: float = 0.01
    object_radius: float = 0.1
    object_height: float = 0.25
    object_margin: float = 0.03
    obstacles: tuple[Obstacle, ...] = ()
    camera_box: tuple[float, float, float] = (0.06, 0.06, 0.05)
    self_collision: bool = True
    disabled_pairs: tuple[tuple[str, str], ...] = ()
    check_step_rad: float = 0.02
    source: str = ""

    @classmethod
    def from_mapping(cls, raw: dict[str, Any] | None, source: str) -> PlanningSceneConfig:
        """Read the ``planning_scene:`` mapping of the file ``source`` (None: the defaults); a bad key raises
        PlanningSceneError naming the key and the file."""
        known = tuple(f.name for f in fields(cls) if f.name != "source")
        data = _mapping(raw, source, "planning_scene", known)
        out: dict[str, Any] = {"source": source}
        k = "planning_scene."
        if "table_height" in data:
            out["table_height"] = _number(data["table_height"], source, k + "table_height")
        for key in ("table_margin", "object_margin"):
            if key in data:
                out[key] = _number(data[key], source, k + key, lambda v: v >= 0, "a length >= 0 in m")
        for key in ("object_radius", "object_height"):
            if key in data:
                out[key] = _number(data[key], source, k + key, lambda v: v > 0, "a positive length in m")
        if "obstacles" in data:
            raw_obs = data["obstacles"] if data["obstacles"] is not None else []
            if not isinstance(raw_obs, list):
                raise _fail(source, k + "obstacles", "a list of obstacles", raw_obs)
            obstacles = tuple(Obstacle.from_mapping(o, source, f"{k}obstacles[{i}]") for i, o in enumerate(raw_obs))
            names = [o.name for o in obstacles]
            taken = sorted({n for n in names if names.count(n) > 1 or n in (TABLE, OBJECT, CAMERA)})
            if taken:
                raise PlanningSceneError(f"{source}: {k}obstacles: names must be unique and not table, object or "
                                         f"camera: {', '.join(taken)}")
            out["obstacles"] = obstacles
        if "camera_box" in data:
            box = _numbers(data["camera_box"], 3, source, k + "camera_box", lambda v: v >= 0,
                           "3 lengths >= 0 in m [x, y, z] (0: no housing)")
            out["camera_box"] = (box[0], box[1], box[2])
        if "self_collision" in data:
            if not isinstance(data["self_collision"], bool):
                raise _fail(source, k + "self_collision", "true or false", data["self_collision"])
            out["self_collision"] = data["self_collision"]
        if "disabled_pairs" in data:
            pairs = data["disabled_pairs"] if data["disabled_pairs"] is not None else []
            want = "a list of [body, body] name pairs"
            if not isinstance(pairs, list):
                raise _fail(source, k + "disabled_pairs", want, pairs)
            for p in pairs:
                if (not isinstance(p, list | tuple) or len(p) != 2 or not all(isinstance(n, str) for n in p)
                        or p[0] == p[1]):
                    raise _fail(source, k + "disabled_pairs", want, p)
            out["disabled_pairs"] = tuple((str(a), str(b)) for a, b in pairs)
        if "check_step_rad" in data:
            out["check_step_rad"] = _number(data["check_step_rad"], source, k + "check_step_rad",
                                            lambda v: 0 < v <= 0.5, "a joint step in (0, 0.5] rad")
        return cls(**out)

    @property
    def camera_housing(self) -> bool:
        """Whether the camera housing is a body of the scene (every side of ``camera_box`` positive)."""
        return all(v > 0 for v in self.camera_box)


@dataclass(frozen=True)
class MotionSettings:
    """How ``core.motion.MotionPlanner`` plans and times a move (the module docstring lists the keys)."""

    velocity_scale: float = 0.5
    max_velocity_rad_s: float = 0.0
    acceleration_rad_s2: tuple[float, ...] = (2.0,)
    planning_time_s: float = 1.0
    planner_range_rad: float = 0.0
    seed: int = 0
    simplify_steps: int = 100
    interpolation: str = "linear"
    samples: int = 50
    gridpoints: int = 50
    limit_tolerance_rad: float = 1e-3

    @classmethod
    def from_mapping(cls, raw: dict[str, Any] | None, source: str) -> MotionSettings:
        """Read the ``motion:`` mapping of the file ``source`` (None: the defaults); a bad key raises
        PlanningSceneError naming the key and the file."""
        data = _mapping(raw, source, "motion", tuple(f.name for f in fields(cls)))
        out: dict[str, Any] = {}
        k = "motion."
        if "velocity_scale" in data:
            out["velocity_scale"] = _number(data["velocity_scale"], source, k + "velocity_scale",
                                            lambda v: 0 < v <= 1, "a fraction in (0, 1]")
        if "max_velocity_rad_s" in data:
            out["max_velocity_rad_s"] = _number(data["max_velocity_rad_s"], source, k + "max_velocity_rad_s",
                                                lambda v: v >= 0, "a speed >= 0 rad/s (0: no cap)")
        if "acceleration_rad_s2" in data:
            acc = data["acceleration_rad_s2"]
            want = "a positive acceleration in rad/s^2, or a list of one per arm joint"
            values = acc if isinstance(acc, list | tuple) else [acc]
            if not values:
                raise _fail(source, k + "acceleration_rad_s2", want, acc)
            out["acceleration_rad_s2"] = tuple(_number(v, source, k + "acceleration_rad_s2", lambda v: v > 0, want)
                                               for v in values)
        if "planning_time_s" in data:
            out["planning_time_s"] = _number(data["planning_time_s"], source, k + "planning_time_s",
                                             lambda v: 0 < v <= 60, "a time budget in (0, 60] s")
        if "planner_range_rad" in data:
            out["planner_range_rad"] = _number(data["planner_range_rad"], source, k + "planner_range_rad",
                                               lambda v: v >= 0, "a joint distance >= 0 rad (0: OMPL's default)")
        if "seed" in data:
            out["seed"] = _integer(data["seed"], source, k + "seed", 0, "an integer >= 0")
        if "simplify_steps" in data:
            out["simplify_steps"] = _integer(data["simplify_steps"], source, k + "simplify_steps", 0,
                                             "an integer >= 0")
        if "interpolation" in data:
            if data["interpolation"] not in INTERPOLATIONS:
                raise _fail(source, k + "interpolation", f"one of {', '.join(INTERPOLATIONS)}", data["interpolation"])
            out["interpolation"] = str(data["interpolation"])
        if "samples" in data:
            out["samples"] = _integer(data["samples"], source, k + "samples", 2, "an integer >= 2")
        if "gridpoints" in data:
            out["gridpoints"] = _integer(data["gridpoints"], source, k + "gridpoints", 3, "an integer >= 3")
        if "limit_tolerance_rad" in data:
            out["limit_tolerance_rad"] = _number(data["limit_tolerance_rad"], source, k + "limit_tolerance_rad",
                                                 lambda v: 0 <= v <= 0.1, "an angle in [0, 0.1] rad")
        return cls(**out)

    def accelerations(self, n_joints: int) -> tuple[float, ...]:
        """The acceleration limit of each of ``n_joints`` arm joints (one value is every joint's)."""
        if len(self.acceleration_rad_s2) == 1:
            return self.acceleration_rad_s2 * n_joints
        if len(self.acceleration_rad_s2) != n_joints:
            raise PlanningSceneError(f"motion.acceleration_rad_s2 has {len(self.acceleration_rad_s2)} values for "
                                     f"{n_joints} arm joints: give one value or one per joint")
        return self.acceleration_rad_s2
