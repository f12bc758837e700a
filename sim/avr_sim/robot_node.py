"""``robot``: a pybullet arm as a stand-in robot that speaks only a real cell's standard interfaces.

The arm is the one of an arm configuration (parameter ``arm_config``: a shipped name in ``avr_nodes/config/arms/``
or a YAML path; ``core.arm_config``), drawn from its URDF at its base pose with the camera housing on its tool
(``arm_scene``); the object is one of an object set (``object_set``: a built-in name or an object-set YAML file).
Like a ros2_control arm with a joint trajectory controller and a camera driver: it takes
``trajectory_msgs/JointTrajectory`` on ``arm_controller/joint_trajectory`` (the configuration's arm joints and its
turntable joint if it has one, any subset, any order, one point or many) and plays it back from its start state
(``playback``: cubic Hermite between points when every point has velocities, else linear; times x ``time_scale``),
landing on the final point plus Gaussian joint noise (``joint_noise_sigma_rad``, seeded: the motion noise of
execution); publishes ``sensor_msgs/JointState`` on ``joint_states`` at ``joint_state_rate_hz`` (the arm joints, the
locked joints, the turntable) and the camera's ``camera/image_raw`` + ``camera/camera_info`` (its optical frame, its
own ``width`` x ``height``) at ``camera_rate_hz``, every message stamped with the time of measurement; a frame is
rendered from the camera frame the arm configuration's kinematics gives (the driver's) and again only when the arm,
the turntable or the object changed. A trajectory naming an unknown joint is rejected (logged). Evaluation
episodes only: a JSON reset request on ``avr/sim/place`` puts that object in the cell (on the turntable, or on the
table turned by the request's ``object_yaw_deg``), reseeds the noise and is acknowledged on ``avr/sim/placed``
(``avr_interfaces.conversions.Placement``, with the request's header).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import pybullet as p
from rclpy.node import Node
from sensor_msgs.msg import Image
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from avr_interfaces import conversions as cv
from avr_interfaces import frames, topics
from avr_interfaces.convert.trajectory import PinholeCamera, camera_info_to_msg
from avr_nodes.core.arm_config import DEFAULT_ARM, load_arm_config
from avr_nodes.core.params import Param, ParameterError
from avr_nodes.nodes.common import LOG_THROTTLE_S, declare, run_single, scenario_setting

from .arm_scene import ARM_MESHES, ArmScene
from .client import PybulletClientOwner
from .objects import OBJECT_SETS, object_set
from .playback import Playback
from .stage import finish_image

PARAMETERS: tuple[Param, ...] = (
    Param("arm_config", DEFAULT_ARM, "arm configuration: a shipped name (avr_nodes/config/arms/) or a YAML path"),
    Param("arm_meshes", "coarse", "draw the arm with its collision geometry (coarse, fast) or its visual meshes "
          "(full); the arm is never in the image", choices=ARM_MESHES),
    scenario_setting("object_set", f"object set: {', '.join(OBJECT_SETS)} or an object set YAML file"),
    Param("object", "", "class in the cell at start ('' = the set's first)"),
    scenario_setting("seed", "seed of the joint noise and image noise (a placement's seed restarts it)"),
    Param("joint_noise_sigma_rad", 0.002, "Gaussian noise of each executed joint goal, rad", lo=0.0, hi=0.5),
    Param("width", 128, "camera width, pixels", lo=8, hi=2048),
    Param("height", 128, "camera height, pixels", lo=8, hi=2048),
    scenario_setting("fov_deg", "camera vertical field of view, degrees"),
    Param("encoding", "rgb8", "camera encoding: mono8, rgb8 or bgr8", choices=tuple(cv.IMAGE_ENCODINGS)),
    scenario_setting("image_noise_sigma", "Gaussian image noise, grey levels"),
    scenario_setting("background", "background: uniform, mild or heavy"),
    Param("background_seed", 0, "seed of the clutter layout", lo=0, hi=2**31 - 1),
    Param("time_scale", 1.0, "execution time = the trajectory's time_from_start x this (0: at once)", lo=0.0, hi=100.0),
    Param("joint_state_rate_hz", 50.0, "joint_states rate", lo=1.0, hi=1000.0),
    Param("camera_rate_hz", 30.0, "camera rate (0: the camera is silent)", lo=0.0, hi=240.0),
    Param("execute", True, "execute trajectories (false: accept and ignore them, a stuck controller)"),
    Param("cache_dir", "", "cache directory of the generated assets ('' = the default)"),
)


class ArmSimulation(PybulletClientOwner):
    """A pybullet DIRECT client holding the :class:`ArmScene` of an arm configuration and an object set."""

    def __init__(self, object_set_name: str, arm_config: str, object: str | None = None, background: str = "uniform",
                 background_seed: int = 0, cache_dir: str | None = None, arm_meshes: str = "coarse") -> None:
        objects = object_set(object_set_name)
        config = load_arm_config(arm_config)
        self.client = p.connect(p.DIRECT)
        try:
            self.scene = ArmScene(self.client, objects, config, background, background_seed, cache_dir, arm_meshes)
            self.scene.place(objects.check_class(object or objects.class_names[0]))
        except BaseException:
            self.close()
            raise


class RobotNode(Node):
    """The stand-in robot; ``settings`` (optional) replaces parameter defaults."""

    def __init__(self, settings: dict[str, Any] | None = None, node_name: str = "robot", **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        settings = dict(settings or {})
        params = [replace(p, default=p.check(settings[p.name], "robot")) if p.name in settings else p
                  for p in PARAMETERS]
        self.params: dict[str, Any] = declare(self, params, read_only=True)
        pr = self.params
        for key, load in (("object_set", object_set), ("arm_config", load_arm_config)):
            try:  # a bad name or file: one line naming the parameter, before anything is built
                load(pr[key])
            except ValueError as err:  # ArmConfigError, ObjectSetFileError, an unknown name
                raise ParameterError(f"robot: parameter '{key}': {err}") from None
        try:
            self.sim = ArmSimulation(pr["object_set"], pr["arm_config"], pr["object"] or None, pr["background"],
                                     pr["background_seed"], pr["cache_dir"] or None, pr["arm_meshes"])
        except ValueError as err:  # an unknown class, a configuration pybullet cannot load as pinocchio does
            raise ParameterError(f"robot: {err}") from None
        self.scene: ArmScene = self.sim.scene
        self.names: list[str] = self.scene.joint_names  # arm joints, locked joints, the turntable (if any)
        self.movable: list[str] = self.scene.movable  # what a trajectory commands: arm joints, the turntable
        self.n_arm = len(self.scene.config.arm_joints)
        lower, upper = self.scene.kinematics.lower, self.scene.kinematics.upper
        self.limits = (lower + 1e-4, upper - 1e-4)
        self.rng = np.random.default_rng(pr["seed"])
        self.camera = PinholeCamera.from_fov(pr["width"], pr["height"], pr["fov_deg"])
        self._motion: tuple[Playback, int] | None = None  # the trajectory played back, its start (ns)
        self._frame: np.ndarray | None = None  # the last rendered frame (None: render again)
        self.trajectories = 0
        self.placements = 0
        self.pub_joints = topics.create_publisher(self, topics.ROBOT_JOINT_STATES)
        self.pub_image = topics.create_publisher(self, topics.CAMERA_IMAGE)
        self.pub_info = topics.create_publisher(self, topics.CAMERA_INFO)
        self.pub_placed = topics.create_publisher(self, topics.SIM_PLACED)
        self.subs = [topics.create_subscription(self, topics.JOINT_TRAJECTORY, self.on_trajectory),
                     topics.create_subscription(self, topics.SIM_PLACE, self.on_place)]
        self.clocks = [self.create_timer(1.0 / pr["joint_state_rate_hz"], self.tick)]
        if pr["camera_rate_hz"] > 0:
            self.clocks.append(self.create_timer(1.0 / pr["camera_rate_hz"], self.capture))

    def _now(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    @property
    def q(self) -> np.ndarray:
        """The positions of ``names`` now (rad, m)."""
        return self.scene.joint_positions()

    def _movable_positions(self) -> np.ndarray:
        scene = self.scene
        return np.append(scene.q, scene.turntable_rad) if scene.turntable else scene.q.copy()

    # ------------------------------------------------------------------ controller
    def on_trajectory(self, msg: JointTrajectory) -> None:
        try:
            traj = cv.msg_to_trajectory_points(msg)
        except cv.ConversionError as err:
            self.get_logger().error(f"trajectory rejected: {err}", throttle_duration_sec=LOG_THROTTLE_S)
            return
        unknown = [n for n in traj.joint_names if n not in self.movable]
        if unknown:
            self.get_logger().error(f"trajectory rejected: unknown joints {unknown}; this robot has {self.movable}",
                                    throttle_duration_sec=LOG_THROTTLE_S)
            return
        self.trajectories += 1
        if not self.params["execute"]:
            return
        now = self._now()
        start = self._movable_positions()
        start_v = None
        if self._motion is not None:  # a trajectory replacing an unfinished one starts at the current velocity
            playback, t0 = self._motion
            start_v = playback.velocity((now - t0) / 1e9)
        cols = [self.movable.index(n) for n in traj.joint_names]
        positions = np.tile(start, (traj.times.size, 1))  # joints the trajectory leaves out hold still
        positions[:, cols] = traj.positions
        velocities = None
        if traj.velocities is not None:
            velocities = np.zeros_like(positions)
            velocities[:, cols] = traj.velocities
        noise = self.rng.normal(0.0, 1.0, len(self.movable)) * self.params["joint_noise_sigma_rad"]
        goal = positions[-1] + noise
        goal[: self.n_arm] = np.clip(goal[: self.n_arm], *self.limits)
        positions[-1] = goal
        self._motion = (Playback.from_points(start, start_v, traj.times, positions, velocities,
                                             self.params["time_scale"]), now)

    def on_place(self, msg: String) -> None:
        try:
            req = cv.ResetRequest.from_msg(msg)
            name = self.scene.stage.object_set.check_class(req.object)
            self.scene.place(name, getattr(req, "object_yaw_deg", None))
        except ValueError as err:  # ConversionError, an unknown class
            self.get_logger().error(f"placement refused: {err}", throttle_duration_sec=LOG_THROTTLE_S)
            return
        if req.seed is not None:
            self.rng = np.random.default_rng(req.seed)
        self._frame = None
        self.placements += 1
        self.pub_placed.publish(cv.Placement(name, self.scene.object_yaw_deg, req.header).to_msg())

    def tick(self) -> None:
        """Advance the motion and publish the measured joint states."""
        now = self._now()
        if self._motion is not None:
            playback, t0 = self._motion
            t = (now - t0) / 1e9
            q = playback.at(t)
            if t >= playback.duration:
                self._motion = None
            self.scene.set_arm(q[: self.n_arm])
            if self.scene.turntable:
                self.scene.set_turntable(float(q[-1]))
            self._frame = None
        self.pub_joints.publish(cv.joint_state_to_msg(self.names, self.q, cv.make_header(now, frames.BASE)))

    # ------------------------------------------------------------------ camera
    def capture(self) -> None:
        now = self._now()
        if self._frame is None:
            pr = self.params
            rgb, _ = self.scene.render(pr["width"], pr["height"], pr["fov_deg"])
            self._frame = finish_image(rgb, "mono8" if pr["encoding"] == "mono8" else "rgb8",
                                       pr["image_noise_sigma"], self.rng)
        header = cv.make_header(now, frames.CAMERA_OPTICAL)
        image: Image = cv.image_to_msg(self._frame, header, encoding=self.params["encoding"])
        self.pub_info.publish(camera_info_to_msg(self.camera, header, frames.CAMERA_OPTICAL))
        self.pub_image.publish(image)

    def destroy_node(self) -> None:
        self.sim.close()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> None:
    """Entry point ``robot``."""
    run_single(RobotNode, args)


if __name__ == "__main__":
    main()
