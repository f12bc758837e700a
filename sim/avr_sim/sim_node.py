"""``simulator``: the pybullet arm simulation as a ROS 2 node (topics and encodings from ``avr_interfaces``).

Subscribes ``avr/sim/reset`` (JSON ``{header, object, pose_deg, seed}``) and ``avr/move``
(Vector3Stamped, radians); answers each with ``avr/camera_pose`` (PoseStamped, the viewpoint actually
reached, ground truth), ``avr/joint_states`` (JointState) and ``avr/image`` (Image, encoding per
parameter), all stamped with the request's stamp. A request that cannot be executed (unknown object,
elevation outside the band, NaN, wrong shape, unreadable JSON) is refused: a throttled error in the log
and a JSON ``{header, level: "error", message, request}`` on the latched ``avr/sim/status``; the node
keeps running and its state is unchanged. Every request it does not execute is counted in ``dropped``
(a ``Counter`` by kind: ``'refused reset'``, ``'refused move'``, ``'duplicate reset'``, ``'duplicate move'``);
``requests_refused`` is the number of refusals. Parameters are declared read-only with descriptions.

The logic lives in :class:`SimulatorNode`; tests spin it in-process on their own ``rclpy.Context``
(``SimulatorNode(context=ctx)``).
"""
from __future__ import annotations

import logging
import os
from collections import Counter, OrderedDict
from collections.abc import Sequence
from typing import Any

import numpy as np
from rclpy.node import Node

from avr_interfaces import conversions as cv  # type: ignore[attr-defined]
from avr_interfaces import frames, topics  # type: ignore[attr-defined]
from avr_nodes.core.scenario import BACKGROUNDS

from .objects import OBJECT_SETS
from .simulator import RADIUS_RANGE, Simulator, SimulatorError

log = logging.getLogger(__name__)

LOG_THROTTLE_S = 1.0
ENCODINGS = ("mono8", "rgb8", "bgr8")

# name: (default, description, allowed: (lo, hi) or tuple of choices or None)
PARAMETERS: dict[str, tuple[Any, str, Any]] = {
    "object_set": ("cups", "object set: cups, figures or objects10", tuple(OBJECT_SETS)),
    "object": ("", "class put on the turntable at start ('' = the set's first class)", None),
    "start_pose_deg": ([0.0, 45.0], "pose at start, degrees: [azimuth] or [azimuth, elevation] (only the first "
                       "value is used in 1-D)", None),
    "seed": (0, "seed of the motion noise, image noise and object shifts (a reset request's seed restarts it)",
             (0, 2**31 - 1)),
    "motion_sigma_deg": ([2.0], "motion noise sigma per axis, degrees (one value for all axes or one per axis; a "
                         "single number is accepted too, as in a scenario file)", (0.0, 45.0)),
    "image_noise_sigma": (0.0, "Gaussian image noise sigma, grey levels", (0.0, 128.0)),
    "width": (64, "image width, pixels", (8, 2048)),
    "height": (64, "image height, pixels", (8, 2048)),
    "image_width": (0, "image width as a scenario file names it, pixels (0 = use width)", (0, 2048)),
    "image_height": (0, "image height as a scenario file names it, pixels (0 = use height)", (0, 2048)),
    "fov_deg": (30.0, "vertical field of view, degrees", (5.0, 120.0)),
    "radius": (0.0, f"camera distance from the hemisphere centre, m (0 = the object set's default; allowed "
                    f"{RADIUS_RANGE[0]}..{RADIUS_RANGE[1]})", (0.0, RADIUS_RANGE[1])),
    "dims": (1, "pose space: 1 = [azimuth] at fixed_elevation_deg, 2 = [azimuth, elevation]", (1, 2)),
    "fixed_elevation_deg": (30.0, "elevation of 1-D poses, degrees", (10.0, 80.0)),
    "elevation_min_deg": (10.0, "lower edge of the elevation band, degrees", (10.0, 80.0)),
    "elevation_max_deg": (80.0, "upper edge of the elevation band, degrees", (10.0, 80.0)),
    "encoding": ("mono8", "image encoding: mono8, rgb8 or bgr8", ENCODINGS),
    "background": ("uniform", "background: uniform, mild or heavy clutter", BACKGROUNDS),
    "background_seed": (0, "seed of the clutter layout", (0, 2**31 - 1)),
    "object_shift_px": (0.0, "maximum random object shift per axis, pixels at 256x256 (scaled with the width)",
                        (0.0, 64.0)),
    "cache_dir": ("", "cache directory of the generated assets ('' = $AVR_CACHE_DIR, else $XDG_CACHE_HOME/avr, else "
                  "~/.cache/avr)", None),
}
#: parameters that take a number where the default is a list (a scenario file gives one sigma)
DYNAMIC = ("motion_sigma_deg",)


class ParameterError(ValueError):
    """A simulator parameter is of the wrong type or outside its allowed range."""


def _descriptor(description: str, allowed: Any, dynamic: bool = False) -> Any:
    from rcl_interfaces.msg import ParameterDescriptor

    text = "" if allowed is None else (f"one of {list(allowed)}" if isinstance(allowed[0], str)
                                       else f"in [{allowed[0]}, {allowed[1]}]")
    return ParameterDescriptor(description=description, additional_constraints=text, read_only=True,
                               dynamic_typing=dynamic)


def _check(name: str, value: Any) -> Any:
    default, _, allowed = PARAMETERS[name]
    where = f"simulator: parameter '{name}'"
    if isinstance(default, list):
        if name in DYNAMIC and isinstance(value, int | float) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, list | tuple) or not value:
            raise ParameterError(f"{where} must be a non-empty list of numbers, got {value!r}")
        value = [float(v) for v in value]
        values = value
    elif isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ParameterError(f"{where} must be a number, got {value!r}")
        value = float(value)
        values = [value]
    elif isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(f"{where} must be an integer, got {value!r}")
        values = [value]
    else:
        if not isinstance(value, str):
            raise ParameterError(f"{where} must be a string, got {value!r}")
        if allowed is not None and value not in allowed:
            raise ParameterError(f"{where} = {value!r} is not allowed: use one of {list(allowed)}")
        return value
    if allowed is not None:
        for v in values:
            if not (np.isfinite(v) and allowed[0] <= v <= allowed[1]):
                raise ParameterError(f"{where} = {value!r} is outside the allowed range [{allowed[0]}, {allowed[1]}]")
    return value


class SimulatorNode(Node):
    """The simulator node. ``settings`` (optional) replaces parameter defaults (e.g. from a scenario)."""

    def __init__(self, settings: dict[str, Any] | None = None, node_name: str = "simulator", **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        settings = dict(settings or {})
        unknown = set(settings) - set(PARAMETERS)
        if unknown:
            raise ParameterError(f"simulator: unknown settings {sorted(unknown)}; known: {sorted(PARAMETERS)}")
        self.params: dict[str, Any] = {}
        from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

        for name, (default, description, allowed) in PARAMETERS.items():
            try:
                self.declare_parameter(name, settings.get(name, default),
                                       _descriptor(description, allowed, name in DYNAMIC))
            except (InvalidParameterTypeException, InvalidParameterValueException) as err:
                raise ParameterError(f"simulator: parameter '{name}' must be of type {type(default).__name__} "
                                     f"(default {default!r}): {err}") from None
            value = self.get_parameter(name).value
            if value is not None and type(value).__name__ == "array" or isinstance(value, tuple):
                value = list(value)
            self.params[name] = _check(name, value)
        self.sim = self._make_simulator()
        self._start_pose = self._pose_param()
        self.sim.reset(self.params["object"] or self.sim.class_names[0], self._start_pose)
        self._seen: OrderedDict[tuple[str, int], None] = OrderedDict()
        self.pub_image = topics.create_publisher(self, topics.IMAGE)
        self.pub_pose = topics.create_publisher(self, topics.CAMERA_POSE)
        self.pub_joints = topics.create_publisher(self, topics.JOINT_STATES)
        self.pub_status = topics.create_publisher(self, topics.SIM_STATUS)
        self.sub_reset = topics.create_subscription(self, topics.SIM_RESET, self.on_reset)
        self.sub_move = topics.create_subscription(self, topics.MOVE, self.on_move)
        self.requests_done = 0
        self.requests_refused = 0
        self.dropped: Counter[str] = Counter()  # requests not executed, by kind (docs/reliability.md)
        self._status("info", f"simulator ready: object set {self.params['object_set']!r} "
                     f"({', '.join(self.sim.class_names)}), dims {self.sim.dims}, "
                     f"{self.sim.width}x{self.sim.height} {self.params['encoding']}", None)

    # ------------------------------------------------------------------ setup
    def _make_simulator(self) -> Simulator:
        pr = self.params
        if pr["elevation_min_deg"] >= pr["elevation_max_deg"]:
            raise ParameterError(f"simulator: elevation_min_deg ({pr['elevation_min_deg']}) must be below "
                                 f"elevation_max_deg ({pr['elevation_max_deg']})")
        sigma = pr["motion_sigma_deg"]
        if len(sigma) not in (1, pr["dims"]):
            raise ParameterError(f"simulator: motion_sigma_deg must have 1 or {pr['dims']} values, got {sigma}")
        try:
            return Simulator(
                pr["object_set"], object=pr["object"] or None, seed=pr["seed"], motion_sigma_deg=sigma,
                image_noise_sigma=pr["image_noise_sigma"], width=pr["image_width"] or pr["width"],
                height=pr["image_height"] or pr["height"],
                fov_deg=pr["fov_deg"], radius=pr["radius"] or None, dims=pr["dims"],
                fixed_elevation=pr["fixed_elevation_deg"], encoding="mono8" if pr["encoding"] == "mono8" else "rgb8",
                background=pr["background"], background_seed=pr["background_seed"],
                object_shift_px=pr["object_shift_px"],
                elevation_range=(pr["elevation_min_deg"], pr["elevation_max_deg"]),
                cache_dir=pr["cache_dir"] or os.environ.get("AVR_CACHE_DIR") or None)
        except ValueError as err:
            raise ParameterError(f"simulator: {err}") from None

    def _pose_param(self) -> np.ndarray:
        pose = np.asarray(self.params["start_pose_deg"], np.float64)
        dims = self.params["dims"]
        if pose.size < dims:
            raise ParameterError(f"simulator: start_pose_deg needs {dims} values in {dims}-D, got {pose.tolist()}")
        return pose[:dims]

    # ------------------------------------------------------------------ answers
    def _status(self, level: str, message: str, header: Any, **extra: Any) -> None:
        from std_msgs.msg import Header

        self.pub_status.publish(cv.Status(level, message, header or Header(), extra).to_msg())

    def _refuse(self, kind: str, header: Any, message: str) -> None:
        self.requests_refused += 1
        self.dropped[f"refused {kind}"] += 1
        stamp = cv.stamp_to_ns(header) if header is not None else 0
        text = f"refused {kind} (stamp {stamp}): {message}"
        self.get_logger().error(text, throttle_duration_sec=LOG_THROTTLE_S)
        self._status("error", text, header, request=kind)

    def _first_time(self, kind: str, stamp: int) -> bool:
        key = (kind, stamp)
        if stamp and key in self._seen:
            return False
        self._seen[key] = None
        while len(self._seen) > 256:
            self._seen.popitem(last=False)
        return True

    def _publish(self, image: np.ndarray, stamp: int) -> None:
        reached = self.sim.scene.relative_viewpoint()  # azimuth, elevation, radius from forward kinematics
        self.pub_pose.publish(cv.viewpoint_to_pose_msg([reached[0], reached[1]], cv.make_header(stamp, frames.OBJECT),
                                                       radius=reached[2]))
        names, positions = self.sim.joint_state()
        self.pub_joints.publish(cv.joint_state_to_msg(names, positions, cv.make_header(stamp, frames.BASE)))
        self.pub_image.publish(cv.image_to_msg(image, cv.make_header(stamp, frames.CAMERA_OPTICAL),
                                               encoding=self.params["encoding"]))
        self.requests_done += 1

    def _answer(self, kind: str, header: Any, image: np.ndarray, stamp: int) -> None:
        try:
            self._publish(image, stamp)
        except Exception as err:  # reading the state back failed (e.g. the client died just now)
            self._recover(kind, header, err)

    def _recover(self, kind: str, header: Any, err: Exception) -> None:
        what = str(err) if isinstance(err, SimulatorError) else f"{type(err).__name__}: {err}"
        self._refuse(kind, header, f"{what}; restarting the simulation (send a reset)")
        try:
            self.sim.close()
            self.sim = self._make_simulator()
            self.sim.reset(self.params["object"] or self.sim.class_names[0], self._start_pose)
        except Exception as again:  # keep the node alive; every request will say so
            self.get_logger().error(f"simulator restart failed: {again}", throttle_duration_sec=LOG_THROTTLE_S)

    # ------------------------------------------------------------------ callbacks
    def on_reset(self, msg: Any) -> None:
        try:
            req = cv.ResetRequest.from_msg(msg)
        except cv.ConversionError as err:
            self._refuse("reset", None, f"unreadable reset request: {err}")
            return
        stamp = cv.stamp_to_ns(req.header)
        if not self._first_time("reset", stamp):
            self.dropped["duplicate reset"] += 1
            self.get_logger().warning(f"duplicate reset request (stamp {stamp}) ignored",
                                      throttle_duration_sec=LOG_THROTTLE_S)
            return
        if req.object not in self.sim.class_names:
            self._refuse("reset", req.header, f"unknown object {req.object!r}: object set "
                         f"{self.params['object_set']!r} has {list(self.sim.class_names)}")
            return
        try:
            image = self.sim.reset(req.object, req.pose_deg, seed=req.seed)
        except ValueError as err:
            self._refuse("reset", req.header, str(err))
            return
        except Exception as err:  # SimulatorError, or anything unforeseen (pybullet.error): never die, restart
            self._recover("reset", req.header, err)
            return
        self._answer("reset", req.header, image, stamp)

    def on_move(self, msg: Any) -> None:
        stamp = cv.stamp_to_ns(msg.header)
        if not self._first_time("move", stamp):
            self.dropped["duplicate move"] += 1
            self.get_logger().warning(f"duplicate move (stamp {stamp}) ignored", throttle_duration_sec=LOG_THROTTLE_S)
            return
        try:
            action = cv.msg_to_move(msg, self.sim.dims)
            image = self.sim.move(action)
        except ValueError as err:  # ConversionError is a ValueError too
            self._refuse("move", msg.header, str(err))
            return
        except Exception as err:  # SimulatorError, or anything unforeseen (pybullet.error): never die, restart
            self._recover("move", msg.header, err)
            return
        self._answer("move", msg.header, image, stamp)

    def destroy_node(self) -> None:
        self.sim.close()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> None:
    """Entry point ``simulator``: local DDS discovery unless set, spin until Ctrl-C."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    rclpy.init(args=list(args) if args is not None else None)
    node = None
    try:
        node = SimulatorNode()
        rclpy.spin(node)
    except ParameterError as err:
        raise SystemExit(str(err)) from None
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == "__main__":
    main()
