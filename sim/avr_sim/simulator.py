"""The simulator: the Environment protocol of docs/architecture.md on the full pybullet scene. ROS-free.

``Simulator(object_set, ...)``: ``reset(class_index, start_pose) -> image``, ``move(action) -> image``,
``true_pose``, ``joint_state()``, ``camera_pose()``, ``segmentation()``, ``close()``.

A move is relative, in degrees: ``[d_azimuth]`` or ``[d_azimuth, d_elevation]``. The executed move is
``action + N(0, diag(motion_sigma_deg^2))`` (the paper's Eq. 15 motion model; seeded); the executed target
is brought into the space by the core's one rule, ``PoseSpace.wrap`` (azimuth modulo 360, elevation
reflected into the band): a move whose target leaves the band is executed to the reflected pose, never
refused, exactly as ``core.episode.RenderEnvironment`` does. Only real faults are refused with ValueError
and nothing moves (wrong dims, non-finite, a component beyond ``core.types.MAX_MOVE_DEG``:
``PoseSpace.check_move``). The turntable and the arm go to the target (IK within 1 cm / 1 degree, joint
limits respected) and ``true_pose`` is the viewpoint actually reached (from the arm's forward kinematics
and the turntable angle).

``view_limits`` (optional, ``core.views.ViewLimits``): the cell views allowed (the scenario keys
``view_azimuth_sectors`` / ``view_elevation_band``; the node's parameters of the same names). The simulator then
keeps the episode's cell view as ``core.episode.RenderEnvironment`` does (``core.views.CellViews``): a reset draws the
object's yaw offset from the reset's stream (one draw, before anything else), a commanded target outside the limits
and a noisy one outside them go to the nearest allowed view, and ``allowed_moves()`` is the ``MoveSet`` from the
commanded cell view (None without limits).
"""
from __future__ import annotations

import logging
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from avr_nodes.core.arm_config import load_arm_config
from avr_nodes.core.kinematics import move_duration
from avr_nodes.core.scenario import Scenario
from avr_nodes.core.travel import Travel, joint_travel
from avr_nodes.core.types import PoseSpace
from avr_nodes.core.views import CellViews, MoveSet, ViewLimits

from .client import PybulletClientOwner
from .ik import IKError
from .objects import ObjectSet
from .objects import object_set as _object_set
from .scene import TURNTABLE_JOINT, Scene
from .stage import SHIFT_REFERENCE_PX, check_render_settings, finish_image

log = logging.getLogger(__name__)

RADIUS_RANGE = (0.25, 0.45)  # m: the arm reaches the whole band and stays out of view (see docs/simulation.md)


def check_vector(value: object, dims: int, what: str, names: tuple[str, ...]) -> np.ndarray:
    """A finite float vector of length ``dims``; ValueError naming ``what`` otherwise."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be a numeric vector {list(names)} in degrees, got {value!r}") from exc
    if arr.ndim > 1 or arr.size != dims:
        raise ValueError(f"{what} must have {dims} component(s) {list(names)} in degrees, got shape {arr.shape}")
    arr = arr.reshape(-1)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be finite, got {arr.tolist()}")
    return arr


def simulator_arguments(settings: Mapping[str, Any]) -> dict[str, Any]:
    """The ``Simulator`` keyword arguments for settings named as the simulator node's parameters
    (``avr_sim.sim_node.PARAMETERS``: ``width``/``image_width``, ``fixed_elevation_deg``, ``elevation_min_deg``,
    ...): the one translation used by the node, the composition root (``avr_nodes.assembly``) and the tests that
    run the core on the node's simulator. Absent settings keep the Simulator's defaults; the node's "unset"
    values (``object: ''``, ``radius: 0``, ``width: 0``, ``cache_dir: ''``) become the Simulator's
    ``None`` / the other name; the encodings bgr8 and rgb8 both render rgb8 (the node converts)."""
    st = dict(settings)
    out: dict[str, Any] = {}
    same = ("object_set", "seed", "motion_sigma_deg", "image_noise_sigma", "fov_deg", "dims", "background",
            "background_seed", "object_shift_px")
    out.update({key: st[key] for key in same if key in st})
    if "fixed_elevation_deg" in st:
        out["fixed_elevation"] = st["fixed_elevation_deg"]
    for key, arg in (("object", "object"), ("radius", "radius"), ("cache_dir", "cache_dir")):
        if key in st:
            out[arg] = st[key] or None
    for size in ("width", "height"):  # the planner's name first, else the scenario file's (the node's 0: unset)
        if st.get(size) or f"image_{size}" in st:
            out[size] = st.get(size) or st[f"image_{size}"]
    if "encoding" in st:
        out["encoding"] = "mono8" if st["encoding"] == "mono8" else "rgb8"
    if "elevation_min_deg" in st or "elevation_max_deg" in st:
        out["elevation_range"] = (st.get("elevation_min_deg", 10.0), st.get("elevation_max_deg", 80.0))
    if "view_azimuth_sectors" in st or "view_elevation_band" in st:  # the flat lists (ViewLimits.flat_settings)
        flat = ViewLimits().flat_settings()
        limits = ViewLimits.from_flat(st.get("view_azimuth_sectors", flat["view_azimuth_sectors"]),
                                      st.get("view_elevation_band", flat["view_elevation_band"]))
        out["view_limits"] = None if limits.unrestricted else limits
    return out


class SimulatorError(RuntimeError):
    """The simulation cannot go on (e.g. its pybullet client is gone)."""


class Simulator(PybulletClientOwner):
    """A Franka Panda carries the camera around an object on a turntable.

    Parameters: ``object_set`` (name or ObjectSet), ``object`` (class name loaded first; default the first
    class), ``seed`` (motion noise, image noise, object shifts), ``motion_sigma_deg`` (one value or one per
    axis), ``image_noise_sigma`` (grey levels), ``width``/``height``, ``fov_deg``, ``radius`` (m), ``dims``
    (1: pose [azimuth] at ``fixed_elevation``; 2: [azimuth, elevation]), ``fixed_elevation``, ``encoding``
    (mono8|rgb8), ``background`` (uniform|mild|heavy), ``background_seed``, ``object_shift_px`` (max random
    shift per axis, pixels at 256x256), ``elevation_range``, ``space`` (the core's ``PoseSpace`` to use;
    overrides dims and elevation_range), ``cache_dir``. ``simulator_arguments`` maps the simulator node's
    parameters to these arguments.
    """

    def __init__(self, object_set: str | ObjectSet = "cups", object: str | None = None, seed: int = 0,
                 motion_sigma_deg: float | Sequence[float] = Scenario.motion_sigma_deg,
                 image_noise_sigma: float = 0.0, width: int = Scenario.image_width,
                 height: int = Scenario.image_height, fov_deg: float = Scenario.fov_deg, radius: float | None = None,
                 dims: int = 1, fixed_elevation: float = Scenario.fixed_elevation_deg, encoding: str = "mono8",
                 background: str = "uniform",
                 background_seed: int = 0, object_shift_px: float = 0.0,
                 elevation_range: Sequence[float] = (10.0, 80.0), space: PoseSpace | None = None,
                 cache_dir: str | os.PathLike[str] | None = None, rng: int | np.random.Generator | None = None,
                 arm_meshes: str = "coarse", view_limits: ViewLimits | None = None) -> None:
        self.object_set = _object_set(object_set) if isinstance(object_set, str) else object_set
        check_render_settings(width, height, fov_deg, encoding, image_noise_sigma, background)
        lo_hi = (float(elevation_range[0]), float(elevation_range[1]))
        self.space = space if space is not None else PoseSpace(int(dims), lo_hi)
        self.dims = int(self.space.dims)
        self.elevation_range = tuple(float(x) for x in self.space.elevation_range)
        self.class_names = self.object_set.class_names
        self.width, self.height, self.fov_deg = int(width), int(height), float(fov_deg)
        self.encoding, self.image_noise_sigma = encoding, float(image_noise_sigma)
        self.radius = float(self.object_set.default_radius if radius is None else radius)
        if not (np.isfinite(self.radius) and RADIUS_RANGE[0] <= self.radius <= RADIUS_RANGE[1]):
            raise ValueError(f"radius must lie in [{RADIUS_RANGE[0]}, {RADIUS_RANGE[1]}] m (where the arm reaches the "
                             f"whole band and stays out of the view), got {radius}")
        lo, hi = self.elevation_range
        if not (lo >= 10.0 - 1e-9 and hi <= 80.0 + 1e-9):
            raise ValueError(f"elevation_range must lie inside [10, 80] degrees (the arm's band), got {self.elevation_range}")
        self.fixed_elevation = float(fixed_elevation)
        if not (np.isfinite(self.fixed_elevation) and lo <= self.fixed_elevation <= hi):
            raise ValueError(f"fixed_elevation must lie in the band [{lo}, {hi}] deg, got {fixed_elevation}")
        sig = np.broadcast_to(np.asarray(motion_sigma_deg, np.float64), (self.dims,)).copy() \
            if np.ndim(motion_sigma_deg) == 0 or np.size(motion_sigma_deg) in (1, self.dims) else None
        if sig is None or not (np.all(np.isfinite(sig)) and np.all(sig >= 0)):
            raise ValueError(f"motion_sigma_deg must be one value or {self.dims} values >= 0 degrees, "
                             f"got {motion_sigma_deg!r}")
        self.motion_sigma_deg = sig
        if not (np.isfinite(object_shift_px) and 0.0 <= object_shift_px <= 64.0):
            raise ValueError(f"object_shift_px must lie in [0, 64] (pixels at 256x256), got {object_shift_px}")
        self.object_shift_px = float(object_shift_px)
        self.views = None if view_limits is None or view_limits.unrestricted else CellViews(view_limits, self.space)
        self.seed = int(seed)
        if isinstance(rng, np.random.Generator):
            self.rng = rng
        else:
            if rng is not None:
                self.seed = int(rng)
            self.rng = np.random.default_rng(self.seed)
        self.client = p.connect(p.DIRECT)
        if self.client < 0:
            raise SimulatorError("pybullet could not start a DIRECT client")
        try:
            self.scene = Scene(self.client, self.object_set, self.radius, background, int(background_seed), cache_dir,
                               arm_meshes=arm_meshes)
            # every object of the set loaded now (meshes, textures: a few MB each), in class order, the others
            # parked: the first episodes cost no loading, and the memory a run needs is taken before its first one
            for name in self.class_names:
                self.scene.stage.set_object(name)
            self.scene.stage.set_object(object if object is not None else self.class_names[0])
        except BaseException:
            p.disconnect(self.client)
            raise
        self.class_index = self.class_names.index(self.scene.stage.current) \
            if self.scene.stage.current in self.class_names else 0
        self._target = self._full_pose(np.array([0.0] + ([45.0] if self.dims == 2 else [])))
        self._reached: np.ndarray | None = None
        self._shift = (0.0, 0.0)
        self.last_executed_action: np.ndarray | None = None
        #: the last capture's joint-space travel and duration (a reset: none; ``core.travel``)
        self.last_travel = Travel(0.0, 0.0)
        # timing as the shipped arm configuration (config/arms/panda_turntable.yaml) times this Panda's moves
        arm = load_arm_config()
        self._velocity_limits = self.scene.velocity_limits() * arm.velocity_scale
        self._turntable_velocity = arm.turntable_velocity_rad_s

    # ------------------------------------------------------------------ helpers
    def _check_open(self) -> None:
        if self.client < 0 or not p.isConnected(self.client):
            raise SimulatorError("the simulator's pybullet client is disconnected (closed or crashed); "
                                 "create a new Simulator")

    def _full_pose(self, pose: np.ndarray) -> np.ndarray:
        """(azimuth, elevation) from a pose of the simulator's dims."""
        return np.array([pose[0], pose[1] if self.dims == 2 else self.fixed_elevation], np.float64)

    def _check_in_band(self, elevation: float, what: str) -> None:
        lo, hi = self.elevation_range
        if not lo - 1e-9 <= elevation <= hi + 1e-9:
            raise ValueError(f"{what}: elevation {elevation:.3f} deg is outside the allowed band [{lo}, {hi}] deg")

    def _go(self, full: np.ndarray, render: bool = True, start: bool = False) -> np.ndarray:
        """Reach the viewpoint ``full``; its travel is ``last_travel`` (none for an episode's ``start``: the arm's
        way there is not the policy's)."""
        q0 = None if start else self.scene.joint_positions()
        try:
            self.scene.reach(float(full[0]), float(full[1]))
        except IKError as exc:  # should not happen inside the band; keep the simulator usable
            raise ValueError(f"viewpoint azimuth {full[0]:.2f}, elevation {full[1]:.2f} deg is not reachable: {exc}") from exc
        self._target = full
        if q0 is None:
            self.last_travel = Travel(0.0, 0.0)
        else:
            q1 = self.scene.joint_positions()  # arm joints 1-7, two fingers, the turntable
            self.last_travel = Travel(joint_travel(q0[:7], q1[:7], float(q0[-1]), float(q1[-1])),
                                      move_duration(q0[:7], q1[:7], float(q0[-1]), float(q1[-1]),
                                                    self._velocity_limits, self._turntable_velocity))
        az, el, _ = self.scene.relative_viewpoint()
        self._reached = np.array([az, el])
        if self.object_shift_px > 0:
            m = self.object_shift_px * self.width / SHIFT_REFERENCE_PX
            sx, sy = self.rng.uniform(-m, m, 2)
            self._shift = (float(sx), float(sy))
        return self._image() if render else self.true_pose

    def _image(self) -> np.ndarray:
        rgb, _ = self.scene.render(self.width, self.height, self.fov_deg, self._shift)
        return finish_image(rgb, self.encoding, self.image_noise_sigma, self.rng)

    # ------------------------------------------------------------------ Environment protocol
    def reset(self, class_index: int | str, start_pose: np.ndarray | Sequence[float], seed: int | None = None) -> np.ndarray:
        """Put object ``class_index`` (index or name) on the turntable, move to ``start_pose``; first image.

        ``seed`` (optional) restarts the simulator's random stream.
        """
        self._check_open()
        if isinstance(class_index, str):
            name = self.object_set.check_class(class_index)
        else:
            if isinstance(class_index, bool) or not isinstance(class_index, int | np.integer) \
                    or not 0 <= int(class_index) < len(self.class_names):
                raise ValueError(f"class_index must be an integer in [0, {len(self.class_names)}) for "
                                 f"{list(self.class_names)}, got {class_index!r}")
            name = self.class_names[int(class_index)]
        pose = check_vector(start_pose, self.dims, "start_pose", self.space.axis_names)
        full = self._full_pose(pose)
        self._check_in_band(full[1], "start_pose")
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
                raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
            self.rng = np.random.default_rng(int(seed))
            self.seed = int(seed)
        if self.views is not None:  # the cell view drawn in the limits (the relative azimuth is the one given)
            full = self._full_pose(self.views.start(pose, self.rng))
        self.scene.stage.set_object(name)
        self.scene.rest(float(full[1]))  # a reset's outcome must not depend on the previous episode
        self.class_index = self.class_names.index(name) if name in self.class_names else -1
        full[0] = np.mod(full[0], 360.0)
        self.last_executed_action = None
        return self._go(full, start=True)

    def move(self, action: np.ndarray | Sequence[float]) -> np.ndarray:
        """Execute the relative move ``action`` (degrees) plus Gaussian noise; return the new image. A target
        outside the band is reflected into it (``PoseSpace.wrap``), not refused."""
        return self._move(action, render=True)

    def move_without_image(self, action: np.ndarray | Sequence[float]) -> np.ndarray:
        """``move`` without rendering (the same random draws except the image noise); returns ``true_pose``."""
        return self._move(action, render=False)

    def _move(self, action: np.ndarray | Sequence[float], render: bool) -> np.ndarray:
        self._check_open()
        a = self.space.check_move(check_vector(action, self.dims, "move", self.space.axis_names))
        current = self._target[: self.dims]
        if self.views is not None:
            a = self.views.command(a)
        executed = a + self.rng.normal(0.0, 1.0, self.dims) * self.motion_sigma_deg
        target = np.asarray(self.space.wrap(current + executed), np.float64)
        if self.views is not None:
            target = self.views.settle(target)
        self.last_executed_action = executed
        return self._go(self._full_pose(target), render)

    @property
    def true_pose(self) -> np.ndarray:
        """The pose actually reached, degrees (``[azimuth]`` or ``[azimuth, elevation]``)."""
        if self._reached is None:
            raise RuntimeError("no pose yet: call reset() first")
        return self._reached[: self.dims].copy()

    def allowed_moves(self) -> MoveSet | None:
        """The moves whose target cell view is allowed, from the commanded cell view (None without view limits)."""
        if self.views is None:
            return None
        if self._reached is None:
            raise RuntimeError("no pose yet: call reset() first")
        return self.views.allowed_moves()

    @property
    def yaw_offset_deg(self) -> float:
        """The object's yaw offset of this episode (cell azimuth = relative azimuth + it; 0 without view limits)."""
        return 0.0 if self.views is None else float(self.views.yaw_offset)

    @property
    def target_pose(self) -> np.ndarray:
        """The executed (noisy) target the arm was sent to, degrees."""
        return self._target[: self.dims].copy()

    # ------------------------------------------------------------------ extras
    def image(self) -> np.ndarray:
        """Render the current view again (new image noise)."""
        self._check_open()
        return self._image()

    def joint_state(self) -> tuple[list[str], np.ndarray]:
        """(names, positions): the Panda's seven joints and two fingers (rad, m) and the turntable (rad)."""
        self._check_open()
        return [*self.scene.joint_names, TURNTABLE_JOINT], self.scene.joint_positions()

    def camera_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position (m) and orientation (quaternion x, y, z, w) of the camera optical frame
        (z along the optical axis, x right, y down)."""
        self._check_open()
        pos, rot = self.scene.camera_pose_matrix()
        return pos.copy(), Rotation.from_matrix(rot).as_quat()

    def camera_pose_in_object_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """The camera optical frame in the object frame (origin at the hemisphere centre, turning with the object)."""
        pos, quat = self.camera_pose()
        inv = Rotation.from_euler("z", -self.scene.stage.yaw_deg, degrees=True)
        rel = inv.apply(pos - self.scene.stage.centre)
        return rel, (inv * Rotation.from_quat(quat)).as_quat()

    def segmentation(self) -> np.ndarray:
        """The body id per pixel (H, W) int32 of the current view (-1: nothing)."""
        self._check_open()
        _, mask = self.scene.render(self.width, self.height, self.fov_deg, self._shift, segmentation=True)
        assert mask is not None
        return np.where(mask >= 0, mask & ((1 << 24) - 1), -1).astype(np.int32)

    @property
    def arm_body_ids(self) -> tuple[int, int]:
        """Body ids of the arm and the camera housing (for checking segmentation masks)."""
        return self.scene.robot, self.scene.camera_body

