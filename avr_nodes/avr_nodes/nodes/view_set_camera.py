"""``view_set_camera``: a recorded view set (photographs with known poses) played as the graph's camera, in place
of the simulator (topics and encodings from ``avr_interfaces``; docs/your-objects.md).

It takes the simulator's part of the step protocol: ``avr/sim/reset`` (JSON ``{header, object, pose_deg, seed}``)
and ``avr/move`` (Vector3Stamped, radians) are answered with ``avr/camera_pose`` (PoseStamped: the pose of the
recorded view shown, the reached pose), ``avr/camera_info`` (CameraInfo of the image: the view's recorded
intrinsics carried through its crop and resize, else ``PinholeCamera.from_fov`` of the scenario's size and
``fov_deg``, as the simulator node describes its camera) and ``avr/image`` (Image, mono8), in that order, stamped with the
request's stamp. An episode's first image (a reset's) waits, like the simulator's, until the image publisher has
matched the ``avr/image`` readers the request counts (at most ``reader_wait_s``). The work
is the core's ``core.view_sets.ViewSetEnvironment`` over the scenario's test views (the views the model did not
use): the commanded move plus the scenario's Gaussian motion noise (seeded by each reset request), the image the
recorded view nearest to the executed pose. A request it cannot execute (an unknown class, a bad pose or move) is
refused on the latched ``avr/sim/status``, state unchanged. It announces the scenario's simulator settings
(``assembly.simulator_settings``, what the planner compares) and the view set on ``avr/node_info`` under the
simulator's role and name, so the planner's handshake takes it for the simulator.

``planner --scenario S`` brings it up instead of the simulation package's simulator when S has a ``view_set`` (``planner.bringup``);
on its own: ``ros2 run avr_nodes view_set_camera --ros-args -p scenario:=S``.
"""
from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
from rclpy.context import Context
from rclpy.node import Node

from avr_interfaces import conversions as cv
from avr_interfaces import frames, topics
from avr_nodes.assembly import simulator_settings
from avr_nodes.core import view_sets
from avr_nodes.core.params import Param
from avr_nodes.core.scenario import Scenario

from .common import await_image_readers, declare, run_single, scenario_setting
from .components import Components
from .consistency import SIMULATOR, fingerprint

__all__ = ["PARAMETERS", "ViewSetCameraNode", "main", "view_set_camera"]

PARAMETERS: tuple[Param, ...] = (
    Param("scenario", "", "the scenario (a shipped name or a file) whose view_set is played"),
    # the scenario's default and range: the camera distance the node announces (simulator_settings) is the scenario's
    scenario_setting("radius", "the camera distance published with the reached pose, m (photographs carry none)"),
    Param("reader_wait_s", 2.0, "an episode's first image waits at most this long until the avr/image readers the "
          "reset request counts are matched, seconds", lo=0.0, hi=60.0),
)


class ViewSetCameraNode(Node):
    """The node (module doc). ``scenario``: a Scenario (the in-process bring-up), else the ``scenario`` parameter."""

    def __init__(self, scenario: Scenario | None = None, node_name: str = SIMULATOR, **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self.params: dict[str, Any] = declare(self, list(PARAMETERS), read_only=True)
        self.scenario = scenario if scenario is not None else Scenario.load(self.params["scenario"])
        if not self.scenario.view_set:
            raise ValueError(f"view_set_camera: scenario {self.scenario.name!r} has no view_set; give a scenario "
                             "with view_set: FOLDER_OR_MANIFEST")
        if not view_sets.uses.serves(self.scenario, "evaluation"):
            raise ValueError(f"view_set_camera: scenario {self.scenario.name!r} has view_set_uses "
                             f"{list(self.scenario.view_set_uses)}: its episodes render the object set (start the "
                             "simulator node), or add evaluation to view_set_uses")
        self.env = view_sets.scenario_environment(self.scenario, self.scenario.seed)
        self.pub_image = topics.create_publisher(self, topics.IMAGE)
        self.pub_camera_info = topics.create_publisher(self, topics.IMAGE_INFO)
        s = self.scenario
        self.scenario_camera = cv.PinholeCamera.from_fov(int(s.image_width), int(s.image_height), float(s.fov_deg))
        self.pub_pose = topics.create_publisher(self, topics.CAMERA_POSE)
        self.pub_status = topics.create_publisher(self, topics.SIM_STATUS)
        self.subs = [topics.create_subscription(self, topics.SIM_RESET, self.on_reset),
                     topics.create_subscription(self, topics.MOVE, self.on_move)]
        self.requests_done = 0
        self.requests_refused = 0
        views = self.env.recorded.settings()
        settings = {**simulator_settings(self.scenario), "view_set": views["view_set"], "digest": views["digest"]}
        self.node_info = cv.NodeInfo(self.get_name(), SIMULATOR, "", fingerprint(settings), settings)
        self.pub_info = topics.create_publisher(self, topics.NODE_INFO)
        self.pub_info.publish(self.node_info.to_msg())
        self.get_logger().info(f"view_set_camera ready: {views['view_set']} ({', '.join(self.env.class_names)}), "
                               f"{self.env.recorded.size} test views")

    def camera(self) -> cv.PinholeCamera:
        """The intrinsics of the image shown last (module doc)."""
        k = self.env.shown_intrinsics
        w, h = self.scenario_camera.width, self.scenario_camera.height
        return self.scenario_camera if k is None else cv.PinholeCamera(w, h, *k)

    def _answer(self, image: np.ndarray, header: Any) -> None:
        optical = cv.make_header(header, frames.CAMERA_OPTICAL)
        self.pub_pose.publish(cv.viewpoint_to_pose_msg(self.env.true_pose, header, radius=self.params["radius"]))
        self.pub_camera_info.publish(cv.camera_info_to_msg(self.camera(), optical))
        self.pub_image.publish(cv.image_to_msg(image, optical))
        self.requests_done += 1

    def _refuse(self, text: str, header: Any) -> None:
        self.requests_refused += 1
        self.get_logger().error(text, throttle_duration_sec=2.0)
        self.pub_status.publish(cv.Status("error", text, header).to_msg())

    def on_reset(self, msg: Any) -> None:
        try:
            req = cv.ResetRequest.from_msg(msg)
        except (cv.ConversionError, ValueError) as err:
            self._refuse(f"view_set_camera: unreadable reset request ({err})", None)
            return
        names = tuple(self.env.class_names)
        if req.object not in names:
            self._refuse(f"view_set_camera: unknown object {req.object!r}; the view set has {', '.join(names)}",
                         req.header)
            return
        try:
            self.env.rng = np.random.default_rng(req.seed)
            image = self.env.reset(names.index(req.object), np.asarray(req.pose_deg, dtype=np.float64)[
                :self.env.space.dims])
        except ValueError as err:
            self._refuse(f"view_set_camera: reset refused ({err})", req.header)
            return
        await_image_readers(self, self.pub_image, req.image_readers, self.params["reader_wait_s"])
        self._answer(image, req.header)

    def on_move(self, msg: Any) -> None:
        try:
            image = self.env.move(cv.msg_to_move(msg, self.env.space.dims))
        except (cv.ConversionError, ValueError, RuntimeError) as err:
            self._refuse(f"view_set_camera: move refused ({err})", msg.header)
            return
        self._answer(image, msg.header)


def view_set_camera(parts: Components, context: Context) -> ViewSetCameraNode:
    """The node for the in-process graph of ``parts`` (its scenario's parameters, ``Components.scenario_params``)."""
    return ViewSetCameraNode(Scenario.from_params(parts.scenario_params, name=parts.scenario or "custom"),
                             context=context)


def main(argv: Sequence[str] | None = None) -> int:
    run_single(ViewSetCameraNode, sys.argv if argv is None else list(argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
