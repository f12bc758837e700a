"""``robot``: the pybullet arm as a stand-in robot that speaks only a real cell's standard interfaces.

Like a ros2_control arm with a joint trajectory controller and a camera driver: it takes
``trajectory_msgs/JointTrajectory`` on ``arm_controller/joint_trajectory`` (the seven Panda joints and
``turntable_joint``, any subset, any order), moves there in the trajectory's time (linear in joint space, times
``time_scale``) and lands on the goal plus Gaussian joint noise (``joint_noise_sigma_rad``, seeded: the motion noise
of execution); publishes ``sensor_msgs/JointState`` on ``joint_states`` at ``joint_state_rate_hz`` and the camera's
``camera/image_raw`` + ``camera/camera_info`` (its optical frame, its own ``width`` x ``height``) at
``camera_rate_hz``, every message stamped with the time of measurement. A trajectory naming an unknown joint is
rejected (logged). Evaluation episodes only: a JSON reset request on ``avr/sim/place`` puts that object on the
turntable and reseeds the noise. Rendering reuses avr_sim's ``Simulator`` scene (the arm, the turntable, the
camera); a frame is rendered again only when the arm, the turntable or the object changed.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import Image
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from avr_interfaces import conversions as cv
from avr_interfaces import frames, topics
from avr_interfaces.convert.trajectory import PinholeCamera, camera_info_to_msg, msg_to_joint_trajectory
from avr_nodes.core.params import Param
from avr_nodes.nodes.common import LOG_THROTTLE_S, declare, run_single

from .objects import OBJECT_SETS
from .scene import ARM_JOINTS
from .simulator import Simulator
from .stage import finish_image

PARAMETERS: tuple[Param, ...] = (
    Param("object_set", "cups", "object set on the turntable", choices=tuple(OBJECT_SETS)),
    Param("object", "", "class on the turntable at start ('' = the set's first)"),
    Param("seed", 0, "seed of the joint noise and image noise (a placement's seed restarts it)", lo=0, hi=2**31 - 1),
    Param("joint_noise_sigma_rad", 0.002, "Gaussian noise of each executed joint goal, rad", lo=0.0, hi=0.5),
    Param("width", 128, "camera width, pixels", lo=8, hi=2048),
    Param("height", 128, "camera height, pixels", lo=8, hi=2048),
    Param("fov_deg", 30.0, "camera vertical field of view, degrees", lo=5.0, hi=120.0),
    Param("encoding", "rgb8", "camera encoding: mono8, rgb8 or bgr8", choices=tuple(cv.IMAGE_ENCODINGS)),
    Param("image_noise_sigma", 0.0, "Gaussian image noise, grey levels", lo=0.0, hi=128.0),
    Param("background", "uniform", "background: uniform, mild or heavy", choices=("uniform", "mild", "heavy")),
    Param("background_seed", 0, "seed of the clutter layout", lo=0, hi=2**31 - 1),
    Param("time_scale", 1.0, "execution time = the trajectory's time_from_start x this (0: at once)", lo=0.0, hi=100.0),
    Param("joint_state_rate_hz", 50.0, "joint_states rate", lo=1.0, hi=1000.0),
    Param("camera_rate_hz", 30.0, "camera rate (0: the camera is silent)", lo=0.0, hi=240.0),
    Param("execute", True, "execute trajectories (false: accept and ignore them, a stuck controller)"),
    Param("cache_dir", "", "cache directory of the generated assets ('' = the default)"),
)


class RobotNode(Node):
    """The stand-in robot; ``settings`` (optional) replaces parameter defaults."""

    def __init__(self, settings: dict[str, Any] | None = None, node_name: str = "robot", **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        from dataclasses import replace

        settings = dict(settings or {})
        params = [replace(p, default=p.check(settings[p.name], "robot")) if p.name in settings else p
                  for p in PARAMETERS]
        self.params: dict[str, Any] = declare(self, params, read_only=True)
        pr = self.params
        self.sim = Simulator(pr["object_set"], object=pr["object"] or None, seed=pr["seed"],
                             cache_dir=pr["cache_dir"] or None, background=pr["background"],
                             background_seed=pr["background_seed"])
        self.names: list[str] = self.sim.joint_state()[0]  # seven arm joints, two fingers, the turntable
        self.q = self.sim.joint_state()[1]
        self.movable = [*self.names[: len(ARM_JOINTS)], self.names[-1]]
        self.rng = np.random.default_rng(pr["seed"])
        self.camera = PinholeCamera.from_fov(pr["width"], pr["height"], pr["fov_deg"])
        self._motion: tuple[np.ndarray, np.ndarray, int, int] | None = None  # start q, goal q, t0, t1 (ns)
        self._frame: np.ndarray | None = None  # the last rendered frame (None: render again)
        self.trajectories = 0
        self.pub_joints = topics.create_publisher(self, topics.ROBOT_JOINT_STATES)
        self.pub_image = topics.create_publisher(self, topics.CAMERA_IMAGE)
        self.pub_info = topics.create_publisher(self, topics.CAMERA_INFO)
        self.subs = [topics.create_subscription(self, topics.JOINT_TRAJECTORY, self.on_trajectory),
                     topics.create_subscription(self, topics.SIM_PLACE, self.on_place)]
        self.clocks = [self.create_timer(1.0 / pr["joint_state_rate_hz"], self.tick)]
        if pr["camera_rate_hz"] > 0:
            self.clocks.append(self.create_timer(1.0 / pr["camera_rate_hz"], self.capture))

    def _now(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    # ------------------------------------------------------------------ controller
    def on_trajectory(self, msg: JointTrajectory) -> None:
        try:
            names, goal, duration = msg_to_joint_trajectory(msg)
        except cv.ConversionError as err:
            self.get_logger().error(f"trajectory rejected: {err}", throttle_duration_sec=LOG_THROTTLE_S)
            return
        unknown = [n for n in names if n not in self.movable]
        if unknown:
            self.get_logger().error(f"trajectory rejected: unknown joints {unknown}; this robot has {self.movable}",
                                    throttle_duration_sec=LOG_THROTTLE_S)
            return
        self.trajectories += 1
        if not self.params["execute"]:
            return
        target = self.q.copy()
        for n, v in zip(names, goal):
            target[self.names.index(n)] = v
        arm = slice(0, len(ARM_JOINTS))
        noise = self.rng.normal(0.0, 1.0, len(self.movable)) * self.params["joint_noise_sigma_rad"]
        target[arm] = np.clip(target[arm] + noise[:-1], self.sim.scene.ik.lower, self.sim.scene.ik.upper)
        target[-1] = target[-1] + noise[-1]
        t0 = self._now()
        self._motion = (self.q.copy(), target, t0, t0 + int(duration * self.params["time_scale"] * 1e9))

    def on_place(self, msg: String) -> None:
        try:
            req = cv.ResetRequest.from_msg(msg)
            self.sim.scene.stage.set_object(self.sim.object_set.check_class(req.object))
            self.sim.scene.stage.set_yaw(self.sim.scene.stage.yaw_deg)  # the new object at the turntable's angle
        except ValueError as err:  # ConversionError, an unknown class
            self.get_logger().error(f"placement refused: {err}", throttle_duration_sec=LOG_THROTTLE_S)
            return
        if req.seed is not None:
            self.rng = np.random.default_rng(req.seed)
        self._frame = None

    def tick(self) -> None:
        """Advance the motion and publish the measured joint states."""
        now = self._now()
        if self._motion is not None:
            start, goal, t0, t1 = self._motion
            alpha = 1.0 if t1 <= t0 else min(1.0, (now - t0) / (t1 - t0))
            self.q = start + alpha * (goal - start)
            if alpha >= 1.0:
                self._motion = None
            self._apply()
        self.pub_joints.publish(cv.joint_state_to_msg(self.names, self.q, cv.make_header(now, frames.BASE)))

    def _apply(self) -> None:
        scene = self.sim.scene
        arm = self.q[: len(ARM_JOINTS)]
        scene.ik.set_joints(arm)
        scene.q = arm.copy()
        scene.stage.set_yaw(float(np.degrees(self.q[-1])))
        scene.place_camera_body()  # the housing follows the hand (as Scene.reach_world does)
        self._frame = None

    # ------------------------------------------------------------------ camera
    def capture(self) -> None:
        now = self._now()
        if self._frame is None:
            pr = self.params
            rgb, _ = self.sim.scene.render(pr["width"], pr["height"], pr["fov_deg"])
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
