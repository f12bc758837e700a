"""``simulator``: the pybullet arm simulation as a ROS 2 node (topics and encodings from ``avr_interfaces``).

Subscribes ``avr/sim/reset`` (JSON ``{header, object, pose_deg, seed}``) and ``avr/move``
(Vector3Stamped, radians); answers each with ``avr/camera_pose`` (PoseStamped, the viewpoint actually
reached, ground truth), ``avr/joint_states`` (JointState) and ``avr/image`` (Image, encoding per
parameter), all stamped with the request's stamp. At start-up it announces its render and motion settings on the
latched ``avr/node_info`` (the planner compares them with its scenario's) and, started on its own, logs them in one
"ready" line. A move whose target leaves the elevation band is executed
to the reflected pose (the core's one rule, ``PoseSpace.wrap``; the camera pose says where the camera went),
never refused. A request that cannot be executed (unknown object, a reset pose outside the band, NaN, wrong
shape, a move beyond ``core.types.MAX_MOVE_DEG``, unreadable JSON) is refused: a throttled error in the log
and a JSON ``{header, level: "error", message, request}`` on the latched ``avr/sim/status``; the node
keeps running and its state is unchanged. Every request it does not execute is counted in ``dropped``
(a ``Counter`` by kind: ``'refused reset'``, ``'refused move'``, ``'duplicate reset'``, ``'duplicate move'``);
``requests_refused`` is the number of refusals. Parameters are declared read-only with descriptions.

View limits (parameters ``view_azimuth_sectors``, flat ``[lo, hi, ...]`` cell-frame degrees, and
``view_elevation_band``; the defaults allow every view): the simulator keeps the episode's cell view
(``Simulator(view_limits=...)``, as ``core.episode.RenderEnvironment``) and publishes the allowed moves from it on
``avr/allowed_moves`` before each capture's image, with the capture's stamp. Without limits nothing is published
there and the two parameters are not announced (the settings of an unlimited simulator are as before).

The logic lives in :class:`SimulatorNode`; tests spin it in-process on their own ``rclpy.Context``
(``SimulatorNode(context=ctx)``).
"""
from __future__ import annotations

import logging
from collections import Counter, OrderedDict
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from geometry_msgs.msg import Vector3Stamped
from rclpy.node import Node
from std_msgs.msg import Header, String

from avr_interfaces import conversions as cv
from avr_interfaces import frames, topics
from avr_nodes.core.params import Param, ParameterError, ParamValue
from avr_nodes.core.scenario import SCENARIO_PARAMS
from avr_nodes.core.views import FLAT_ANY_ELEVATION, FLAT_EVERY_AZIMUTH
from avr_nodes.nodes.common import (
    LOG_THROTTLE_S,
    MAX_REPORT,
    StampWindow,
    await_image_readers,
    clip,
    declare,
    future_margin_param,
    heard,
    node_clock_ns,
    run_single,
    scenario_setting,
)
from avr_nodes.nodes.consistency import SIMULATOR, fingerprint

from .objects import OBJECT_SETS, object_set
from .simulator import RADIUS_RANGE, Simulator, SimulatorError, simulator_arguments

log = logging.getLogger(__name__)

#: the image size the planner gives as ``width`` / ``height`` (0: the scenario file's ``image_width`` /
#: ``image_height``); a size given is checked against the scenario's range
SIZE_ALIASES = {"width": "image_width", "height": "image_height"}

#: the simulator's parameters (read-only; a scenario file is a valid parameter file: its render and motion settings
#: are parameters of the same name, default and range)
PARAMETERS: tuple[Param, ...] = (
    scenario_setting("object_set", f"object set: {', '.join(OBJECT_SETS)} or an object set YAML file"),
    Param("object", "", "class put on the turntable at start ('' = the set's first class)"),
    Param("start_pose_deg", [0.0, 45.0], "pose at start, degrees: [azimuth] or [azimuth, elevation] (only the first "
          "value is used in 1-D)"),
    scenario_setting("seed", "seed of the motion noise, image noise and object shifts (a reset request's seed "
                     "restarts it)"),
    scenario_setting("motion_sigma_deg", "motion noise sigma per axis, degrees (one value for all axes or one per "
                     "axis; a single number is accepted too, as in a scenario file)", per_axis=True),
    scenario_setting("image_noise_sigma", "Gaussian image noise sigma, grey levels"),
    Param("width", 0, "image width, pixels (0 = image_width)", lo=0, hi=SCENARIO_PARAMS["image_width"].hi),
    Param("height", 0, "image height, pixels (0 = image_height)", lo=0, hi=SCENARIO_PARAMS["image_height"].hi),
    scenario_setting("image_width", "image width as a scenario file names it, pixels (used when width is 0)"),
    scenario_setting("image_height", "image height as a scenario file names it, pixels (used when height is 0)"),
    scenario_setting("fov_deg", "vertical field of view, degrees"),
    scenario_setting("radius", f"camera distance from the hemisphere centre, m (the arm allows "
                     f"{RADIUS_RANGE[0]}..{RADIUS_RANGE[1]})"),
    scenario_setting("dims", "pose space: 1 = [azimuth] at fixed_elevation_deg, 2 = [azimuth, elevation]"),
    scenario_setting("fixed_elevation_deg", "elevation of 1-D poses, degrees (inside the elevation band)"),
    scenario_setting("elevation_min_deg", "lower edge of the elevation band, degrees (the arm allows 10..80)"),
    scenario_setting("elevation_max_deg", "upper edge of the elevation band, degrees (the arm allows 10..80)"),
    Param("encoding", "mono8", "image encoding: mono8, rgb8 or bgr8", choices=tuple(cv.IMAGE_ENCODINGS)),
    scenario_setting("background", "background: uniform, mild or heavy clutter"),
    Param("background_seed", 0, "seed of the clutter layout", lo=0, hi=2**31 - 1),
    scenario_setting("object_shift_px", "maximum random object shift per axis, pixels at 256x256 (scaled with the width)"),
    Param("cache_dir", "", "cache directory of the generated assets ('' = $AVR_CACHE_DIR, else $XDG_CACHE_HOME/avr, "
          "else ~/.cache/avr)"),
    Param("view_azimuth_sectors", list(FLAT_EVERY_AZIMUTH), "reachable cell-frame azimuth sectors, degrees, flat "
          "[lo1, hi1, lo2, hi2, ...] (lo < hi, hi - lo <= 360, may wrap: [300.0, 420.0]); [0.0, 360.0] = every "
          "azimuth (core.views.ViewLimits)", lo=-360.0, hi=720.0),
    Param("view_elevation_band", list(FLAT_ANY_ELEVATION), "reachable elevation band [lo, hi], degrees; [0.0, 90.0] = "
          "the pose space's band", lo=0.0, hi=90.0),
    Param("reader_wait_s", 2.0, "an episode's first image waits at most this long until the avr/image readers the "
          "reset request counts are matched, seconds", lo=0.0, hi=60.0),
    future_margin_param(),
)

#: parameters that are no render or motion setting (or are announced under their effective name)
NOT_ANNOUNCED = frozenset({"object", "start_pose_deg", "cache_dir", "image_width", "image_height", "reader_wait_s",
                           "future_margin_s"})


class SimulatorNode(Node):
    """The simulator node. ``settings`` (optional) replaces parameter defaults (e.g. from a scenario)."""

    def __init__(self, settings: dict[str, ParamValue] | None = None, node_name: str = "simulator", **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        settings = dict(settings or {})
        known = {p.name for p in PARAMETERS}
        unknown = set(settings) - known
        if unknown:
            raise ParameterError(f"simulator: unknown settings {sorted(unknown)}; known: {sorted(known)}")
        params = [replace(p, default=p.check(settings[p.name], "simulator")) if p.name in settings else p
                  for p in PARAMETERS]
        self.params: dict[str, Any] = declare(self, params, read_only=True)
        self.sim = self._make_simulator()
        self._start_pose = self._pose_param()
        self.sim.reset(self.params["object"] or self.sim.class_names[0], self._start_pose)
        self._seen: OrderedDict[tuple[str, int], None] = OrderedDict()
        self.last_executed = 0  # the stamp of the last request carried out: an older one is stale, refused
        # a request stamped far ahead of the clock is refused; one a little ahead counts as its arrival time, so no
        # request can make every later one stale (common.StampWindow)
        self.window = StampWindow(node_clock_ns(self), self.params["future_margin_s"])
        self.pub_image = topics.create_publisher(self, topics.IMAGE)
        self.pub_pose = topics.create_publisher(self, topics.CAMERA_POSE)
        self.pub_joints = topics.create_publisher(self, topics.JOINT_STATES)
        self.pub_travel = topics.create_publisher(self, topics.TRAVEL)
        self.pub_allowed = None if self.sim.views is None else topics.create_publisher(self, topics.ALLOWED_MOVES)
        self.pub_status = topics.create_publisher(self, topics.SIM_STATUS)
        self.sub_reset = topics.create_subscription(self, topics.SIM_RESET, self.on_reset)
        self.sub_move = topics.create_subscription(self, topics.MOVE, self.on_move)
        self.requests_done = 0
        self.requests_refused = 0
        self.dropped: Counter[str] = Counter()  # requests not executed, by kind (docs/reliability.md)
        settings = self.render_settings()
        self.node_info = cv.NodeInfo(self.get_name(), SIMULATOR, "", fingerprint(settings), settings)
        self.pub_info = topics.create_publisher(self, topics.NODE_INFO)
        self.pub_info.publish(self.node_info.to_msg())
        self._status("info", f"simulator ready: object set {self.params['object_set']!r} "
                     f"({', '.join(self.sim.class_names)}), dims {self.sim.dims}, "
                     f"{self.sim.width}x{self.sim.height} {self.params['encoding']}", None)

    # ------------------------------------------------------------------ setup
    def _make_simulator(self) -> Simulator:
        pr = self.params
        if pr["elevation_min_deg"] >= pr["elevation_max_deg"]:
            raise ParameterError(f"simulator: elevation_min_deg ({pr['elevation_min_deg']}) must be below "
                                 f"elevation_max_deg ({pr['elevation_max_deg']})")
        try:  # a built-in name or an object set file (avr_sim.objects)
            object_set(pr["object_set"])
        except ValueError as err:
            raise ParameterError(f"simulator: parameter 'object_set': {err}") from None
        for alias, name in SIZE_ALIASES.items():
            if pr[alias]:  # a size given under the planner's name: the scenario's range too
                replace(SCENARIO_PARAMS[name], name=alias).check(pr[alias], "simulator")
        sigma = pr["motion_sigma_deg"]
        if len(sigma) not in (1, pr["dims"]):
            raise ParameterError(f"simulator: motion_sigma_deg must have 1 or {pr['dims']} values, got {sigma}")
        try:
            return Simulator(**simulator_arguments(pr))
        except ValueError as err:
            raise ParameterError(f"simulator: {err}") from None

    def render_settings(self) -> dict[str, Any]:
        """What the simulator runs with, named as ``avr_nodes.assembly.simulator_settings`` names a scenario's
        (effective values: the image size, the radius and the motion noise per axis the simulation uses), for
        the announcement on ``avr/node_info`` that the planner compares with its scenario."""
        pr, sim = self.params, self.sim
        out = {k: v for k, v in pr.items() if k not in NOT_ANNOUNCED}
        if sim.views is None:  # announced only when limited, as the planner's simulator_settings name them
            out.pop("view_azimuth_sectors", None)
            out.pop("view_elevation_band", None)
        out.update(width=int(sim.width), height=int(sim.height), radius=float(sim.radius),
                   motion_sigma_deg=[float(v) for v in sim.motion_sigma_deg])
        return out

    def _pose_param(self) -> np.ndarray:
        pose = np.asarray(self.params["start_pose_deg"], np.float64)
        dims = self.params["dims"]
        if pose.size < dims:
            raise ParameterError(f"simulator: start_pose_deg needs {dims} values in {dims}-D, got {pose.tolist()}")
        return pose[:dims]

    # ------------------------------------------------------------------ answers
    def _status(self, level: str, message: str, header: Header | None, **extra: Any) -> None:
        self.pub_status.publish(cv.Status(level, message, header or Header(), extra).to_msg())

    def _refuse(self, kind: str, header: Header | None, message: str, counted_as: str = "", **extra: Any) -> None:
        self.requests_refused += 1
        self.dropped[counted_as or f"refused {kind}"] += 1
        stamp = cv.stamp_to_ns(header) if header is not None else 0
        text = f"refused {kind} (stamp {stamp}): {clip(message, MAX_REPORT)}"
        self.get_logger().error(text, throttle_duration_sec=LOG_THROTTLE_S)
        self._status("error", text, header, request=kind, **extra)

    def _stale(self, kind: str, header: Header, stamp: int) -> bool:
        """True (after refusing it, ``stale: true`` on the status) for a request stamped at or before the last
        executed one: an old reset or move sent again mid-episode is not carried out; the episode goes on."""
        topic = topics.SIM_RESET.name if kind == "reset" else topics.MOVE.name
        future = self.window.refusal(topic, stamp)
        if future is not None:
            self._refuse(kind, header, f"{future}; not executed, the episode goes on", counted_as=f"future {kind}",
                         stale=True)
            return True
        if stamp > self.last_executed or (stamp == 0 and self.last_executed == 0):
            return False
        self._refuse(kind, header, f"stale request on '{topic}': stamp {stamp} is not after the last executed "
                     f"request (stamp {self.last_executed}); not executed, the episode goes on",
                     counted_as=f"stale {kind}", stale=True)
        return True

    def _first_time(self, kind: str, stamp: int) -> bool:
        key = (kind, stamp)
        if stamp and key in self._seen:
            return False
        self._seen[key] = None
        while len(self._seen) > 256:
            self._seen.popitem(last=False)
        return True

    def _publish(self, image: np.ndarray, stamp: int) -> None:
        allowed = self.sim.allowed_moves()
        if allowed is not None and self.pub_allowed is not None:  # before the image: the policy needs it for the belief
            self.pub_allowed.publish(cv.AllowedMoves.from_dict(allowed.to_dict(), cv.make_header(stamp)).to_msg())
        reached = self.sim.scene.relative_viewpoint()  # azimuth, elevation, radius from forward kinematics
        self.pub_pose.publish(cv.viewpoint_to_pose_msg([reached[0], reached[1]], cv.make_header(stamp, frames.OBJECT),
                                                       radius=reached[2]))
        if heard(self.pub_joints):
            names, positions = self.sim.joint_state()
            self.pub_joints.publish(cv.joint_state_to_msg(names, positions, cv.make_header(stamp, frames.BASE)))
        travel = self.sim.last_travel
        self.pub_travel.publish(cv.TravelReport(travel.joint_rad, travel.duration_s, cv.make_header(stamp)).to_msg())
        self.pub_image.publish(cv.image_to_msg(image, cv.make_header(stamp, frames.CAMERA_OPTICAL),
                                               encoding=self.params["encoding"]))
        self.requests_done += 1

    def _answer(self, kind: str, header: Header, image: np.ndarray, stamp: int) -> None:
        try:
            self._publish(image, stamp)
        except Exception as err:  # reading the state back failed (e.g. the client died just now)
            if not self.context.ok():  # shutting down (Ctrl-C): nobody to answer, nothing to restart
                return
            self._recover(kind, header, err)

    def _recover(self, kind: str, header: Header, err: Exception) -> None:
        what = str(err) if isinstance(err, SimulatorError) else f"{type(err).__name__}: {err}"
        self._refuse(kind, header, f"{what}; restarting the simulation (send a reset)")
        try:
            self.sim.close()
            self.sim = self._make_simulator()
            self.sim.reset(self.params["object"] or self.sim.class_names[0], self._start_pose)
        except Exception as again:  # keep the node alive; every request will say so
            self.get_logger().error(f"simulator restart failed: {again}", throttle_duration_sec=LOG_THROTTLE_S)

    # ------------------------------------------------------------------ callbacks
    def on_reset(self, msg: String) -> None:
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
        if self._stale("reset", req.header, stamp):
            return
        if req.object not in self.sim.class_names:
            self._refuse("reset", req.header, f"unknown object {clip(repr(req.object))}: object set "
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
        self.last_executed = self.window.settled(stamp)
        await_image_readers(self, self.pub_image, req.image_readers, self.params["reader_wait_s"])
        self._answer("reset", req.header, image, stamp)

    def on_move(self, msg: Vector3Stamped) -> None:
        stamp = cv.stamp_to_ns(msg.header)
        if not self._first_time("move", stamp):
            self.dropped["duplicate move"] += 1
            self.get_logger().warning(f"duplicate move (stamp {stamp}) ignored", throttle_duration_sec=LOG_THROTTLE_S)
            return
        if self._stale("move", msg.header, stamp):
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
        self.last_executed = self.window.settled(stamp)
        self._answer("move", msg.header, image, stamp)

    def destroy_node(self) -> None:
        self.sim.close()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> None:
    """Entry point ``simulator``: local DDS discovery unless set, spin until Ctrl-C (``nodes.common.run_single``)."""
    run_single(SimulatorNode, args)


if __name__ == "__main__":
    main()
