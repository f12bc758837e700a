"""Every topic of the avr graph: name, message type, QoS, publisher, subscribers and meaning.

Names are namespace-relative (no leading slash) under ``avr/``: a node started in namespace ``/r1``
uses ``/r1/avr/move``. Use the constants (``MOVE``, ``IMAGE``, ...) or :data:`TOPICS` instead of
string literals; ``create_publisher(node, MOVE)`` / ``create_subscription(node, MOVE, cb)`` pick the
type and QoS from this table.

The stamp protocol: every message that belongs to a capture carries a ``std_msgs/Header`` whose
stamp identifies that capture (the step). The planner chooses the stamp when it asks for a capture
(the ``sim/reset`` request or a ``move``); the simulator answers with an image carrying the same
stamp, and ``features``, ``belief``, ``termination``, ``pose_estimate`` and ``next_move`` repeat it.
A node can so match the move before an image and the belief after it, and detect stale, duplicate or
missing steps. JSON payloads (std_msgs/String) carry the header as ``{"header": {"stamp": {"sec",
"nanosec"}, "frame_id"}}``; ``class_probabilities`` is the one exception (a latched summary of the
latest belief; ``std_msgs/Float32MultiArray`` has no header).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Generic, TypeVar

from geometry_msgs.msg import PoseStamped, Vector3Stamped
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2
from std_msgs.msg import Float32MultiArray, String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from . import frames, qos

if TYPE_CHECKING:
    from rclpy.node import Node
    from rclpy.publisher import Publisher
    from rclpy.subscription import Subscription

PREFIX = "avr/"

M = TypeVar("M")
"""The message type of a topic."""


@dataclass(frozen=True)
class Topic(Generic[M]):
    """One topic of the graph contract, carrying messages of type ``M``."""

    name: str
    msg_type: type[M]
    qos_name: str  # 'lockstep' or 'latched' (see avr_interfaces.qos)
    publishers: tuple[str, ...]
    subscribers: tuple[str, ...]
    frame_id: str
    meaning: str
    reader_depth: int = 0  # > 0: subscribers keep this many messages (a latched topic with many publishers)
    #: several subscribers in one process (the in-process graph): each message is taken serialized and
    #: deserialized once per process, not once per subscriber (see :func:`create_subscription`)
    shared: bool = False

    @property
    def type_name(self) -> str:
        """The ROS interface name, e.g. ``sensor_msgs/msg/Image``."""
        module = self.msg_type.__module__.split(".")[0]
        return f"{module}/msg/{self.msg_type.__name__}"

    @property
    def qos(self) -> QoSProfile:
        """The profile publishers offer."""
        return qos.profile(self.qos_name)

    @property
    def reader_qos(self) -> QoSProfile:
        """The profile subscribers request: the topic's, with a deeper history if ``reader_depth`` says so (on a
        latched topic every publisher's last message reaches a late subscriber, all at once)."""
        q = self.qos
        if self.reader_depth <= q.depth:
            return q
        return QoSProfile(history=q.history, depth=self.reader_depth, reliability=q.reliability,
                          durability=q.durability)


MOVE = Topic(
    "avr/move", Vector3Stamped, "lockstep", ("planner",), ("simulator", "belief_fusion", "termination"),
    frames.OBJECT,
    "The camera move commanded for the next capture, radians: x = d_azimuth, y = d_elevation (0 in a 1-D "
    "pose space), z = 0. Its stamp is the stamp of the capture it produces.", shared=True)
IMAGE = Topic(
    "avr/image", Image, "lockstep", ("simulator",), ("feature_extractor",), frames.CAMERA_OPTICAL,
    "The camera image of one capture (mono8, rgb8 or bgr8), stamped with the reset request's or move's stamp.",
    reader_depth=8192)  # a real capture survives a flood of thousands of stray images (reliability case 5)
IMAGE_INFO = Topic(
    "avr/camera_info", CameraInfo, "lockstep", ("view_set_camera",), (), frames.CAMERA_OPTICAL,
    "The intrinsics of the capture's avr/image (pinhole, no distortion; its width and height), same stamp, sent "
    "just before the image: nodes.view_set_camera sends the view's recorded intrinsics, else the scenario's fov_deg "
    "(PinholeCamera.from_fov, as avr_sim describes its camera); avr_sim's simulator sends none.")
CAMERA_POSE = Topic(
    "avr/camera_pose", PoseStamped, "lockstep", ("simulator",), ("planner",), frames.OBJECT,
    "Ground truth: the viewpoint actually reached for the capture (camera position on the view sphere "
    "looking at the object origin, see avr_interfaces.frames), same stamp as the image.")
JOINT_STATES = Topic(
    "avr/joint_states", JointState, "lockstep", ("simulator",), (), frames.BASE,
    "The arm's joint positions (radians) at the capture, same stamp as the image; for RViz and bags.")
TRAVEL = Topic(
    "avr/travel", String, "lockstep", ("simulator",), ("planner",), "",
    "JSON {header, joint_rad, duration_s}: the joint-space travel (sum over the arm's joints and the turntable of "
    "|delta q|, rad) and the duration at the arm's velocity limits (s) of the move that produced the capture; 0 "
    "and 0 for an episode's first capture. Same stamp as the image.")
ALLOWED_MOVES = Topic(
    "avr/allowed_moves", String, "lockstep", ("simulator", "viewpoint_driver"), ("viewpoint_policy",), "",
    "JSON {header, azimuth_deg: [[lo, hi], ...], elevation_deg: [lo, hi] | null}: the relative moves (degrees; "
    "azimuth intervals inside [-180, 180], the d_elevation interval in 2-D) whose target view the arm can reach "
    "from the view of the capture with this stamp. Published before that capture's image, and only when the views "
    "are limited (an arm without a turntable, scenario view limits); the policy proposes a move of the set.")
FEATURES = Topic(
    "avr/features", Image, "lockstep", ("feature_extractor",), ("belief_fusion",), frames.CAMERA_OPTICAL,
    "The feature vector of one image: 32FC1 (height 1 for a vector) or 32FC2 (wavelet blocks, two "
    "channels); 64FC1 / 64FC2 carry the exact values (the in-graph default); with the source image's header.")
BELIEF = Topic(
    "avr/belief", PointCloud2, "lockstep", ("belief_fusion",), ("viewpoint_policy", "termination", "planner"),
    frames.OBJECT,
    "The particle set after fusing the capture: float32 fields x, y, z (the viewpoint on a per-class shell, "
    "radius 1 + 0.5 * class, for RViz/Foxglove), class, azimuth, elevation (2-D pose spaces only; radians) "
    "and weight (sums to 1); float64 clouds add azimuth_deg (elevation_deg), the exact core degrees. Same stamp "
    "as the image.", shared=True)
CLASS_PROBABILITIES = Topic(
    "avr/class_probabilities", Float32MultiArray, "latched", ("belief_fusion",), ("planner",), "",
    "p(class) of the latest belief (Eq. 16): one dimension of size K whose label is 'class:' followed by "
    "the comma-separated class names. Latched (transient local).")
TERMINATION = Topic(
    "avr/termination", String, "lockstep", ("termination",), ("planner",), frames.OBJECT,
    "JSON verdict of the termination check for one belief: {header, done, reason ('certainty' | "
    "'t_max' | ''), class, class_index, certainty, t (views fused so far, 1 after the first image)}. Same stamp as the belief.")
POSE_ESTIMATE = Topic(
    "avr/pose_estimate", PoseStamped, "lockstep", ("termination",), ("planner",), frames.OBJECT,
    "The estimated viewpoint of the top class for one belief, encoded like camera_pose. Same stamp as the belief.")
NEXT_MOVE = Topic(
    "avr/next_move", Vector3Stamped, "lockstep", ("viewpoint_policy",), ("planner",), frames.OBJECT,
    "The move the policy proposes after one belief (encoded like move), stamped with the belief's stamp.")
DECISION = Topic(
    "avr/decision", String, "latched", ("planner",), (), frames.OBJECT,
    "JSON final decision of an episode: {header, episode, class, class_index, certainty, views, reason, "
    "pose_deg, true_class, pose_error_deg}; the header is the last capture's. Latched.")
EPISODE = Topic(
    "avr/episode", String, "lockstep", ("planner",),
    ("feature_extractor", "belief_fusion", "viewpoint_policy", "termination"), "",
    "JSON start of an episode: {header, episode, seed, mode, scenario, fingerprints}; the stamp is the first "
    "capture's. Nodes reset their state (a fresh particle set, the step counter) and seed their generators from "
    "it; a node whose fingerprint differs from the one the planner expects of it refuses the episode (avr/errors) "
    "and drops its captures.")
SIM_RESET = Topic(
    "avr/sim/reset", String, "lockstep", ("planner",), ("simulator",), "",
    "JSON reset request {header, object, pose_deg, seed}: put the object of that class in front of the camera "
    "at pose_deg (degrees); answered by an image with the request's stamp.")
SIM_STATUS = Topic(
    "avr/sim/status", String, "latched", ("simulator",), ("planner",), "",
    "JSON simulator status {header, level ('info' | 'error'), message, ...}; an error names the request it "
    "refused (stamp) and what to do.")
ERRORS = Topic(
    "avr/errors", String, "lockstep", ("feature_extractor", "belief_fusion", "viewpoint_policy", "termination"),
    ("planner",), "",
    "JSON processing error {header, node, message}: a node could not handle the message with that stamp; the "
    "planner aborts the step at once instead of waiting for its timeout.")
NODE_INFO = Topic(
    "avr/node_info", String, "latched",
    ("simulator", "feature_extractor", "belief_fusion", "viewpoint_policy", "termination"), ("planner",), "",
    "JSON announcement of what a node runs with, published once at start-up: {header, node, role, scenario, "
    "fingerprint, settings, parameters}. Latched (transient local): every publisher's last message reaches a "
    "late subscriber; the planner refuses to start an episode while a node's settings differ from its scenario's.",
    reader_depth=64)

SIM_PLACE = Topic(
    "avr/sim/place", String, "lockstep", ("viewpoint_driver",), ("robot",), "",
    "Simulator only (evaluation episodes): JSON reset request {header, object, pose_deg, seed[, object_yaw_deg]}; "
    "the stand-in robot puts that object in the cell (without a turntable turned by object_yaw_deg) and reseeds its "
    "noise. A real cell has no such topic.")
SIM_PLACED = Topic(
    "avr/sim/placed", String, "latched", ("robot",), ("planner",), "",
    "Simulator only (evaluation episodes): JSON acknowledgement {header, object, yaw_deg} of a placement on "
    "avr/sim/place, with the reset request's header: that object stands in the cell, turned by yaw_deg about the "
    "workcell z axis. The planner scores an episode of the robot layout only when its reset was acknowledged.")
MARKERS = Topic(
    "avr/markers", MarkerArray, "latched", ("viewpoint_driver",), (), frames.OBJECT,
    "The view hemisphere, the camera's path so far and the next planned viewpoint (RViz / Foxglove).")
TRAJECTORY_PREVIEW = Topic(
    "avr/trajectory_preview", JointTrajectory, "latched", ("viewpoint_driver",), (), frames.BASE,
    "Every trajectory the driver planned, as it would command it on arm_controller/joint_trajectory (all points "
    "with positions, velocities, accelerations, time_from_start); with dry_run the arm gets none of them. Latched.")

TOPICS: tuple[Topic[Any], ...] = (
    MOVE, IMAGE, IMAGE_INFO, CAMERA_POSE, JOINT_STATES, TRAVEL, ALLOWED_MOVES, FEATURES, BELIEF,
    CLASS_PROBABILITIES, TERMINATION, POSE_ESTIMATE, NEXT_MOVE, DECISION, EPISODE, SIM_RESET, SIM_STATUS, ERRORS,
    NODE_INFO, SIM_PLACE, SIM_PLACED, MARKERS, TRAJECTORY_PREVIEW,
)
BY_NAME: dict[str, Topic[Any]] = {t.name: t for t in TOPICS}

# The robot boundary (docs/your-arm.md): the standard names a ros2_control arm and a camera driver use, between the
# viewpoint_driver and the arm (or avr_sim's ``robot`` stand-in); not under ``avr/``, not in TOPICS but in ARM_TOPICS.
# Subscribers of the sensor streams use rclpy's sensor-data QoS (best effort: matches reliable and best-effort publishers).
JOINT_TRAJECTORY = Topic(
    "arm_controller/joint_trajectory", JointTrajectory, "lockstep", ("viewpoint_driver",), ("robot",), "",
    "The arm's (and turntable's) timed, collision-checked move: every point with positions (rad), velocities, "
    "accelerations and time_from_start within the joint limits; what a ros2_control joint_trajectory_controller "
    "takes.")
ROBOT_JOINT_STATES = Topic(
    "joint_states", JointState, "lockstep", ("robot",), ("viewpoint_driver",), frames.BASE,
    "The arm's measured joint positions (radians), stamped with the time of measurement, at the robot's rate.")
CAMERA_IMAGE = Topic(
    "camera/image_raw", Image, "lockstep", ("robot",), ("viewpoint_driver",), frames.CAMERA_OPTICAL,
    "The camera's frames at its own resolution and encoding, stamped with the capture time.")
CAMERA_INFO = Topic(
    "camera/camera_info", CameraInfo, "lockstep", ("robot",), ("viewpoint_driver",), frames.CAMERA_OPTICAL,
    "The camera's intrinsics (pinhole, no distortion), one per frame.")

#: the robot boundary's topics (``avr/sim/place`` and ``avr/markers``, the driver's own, are in TOPICS)
ARM_TOPICS: tuple[Topic[Any], ...] = (JOINT_TRAJECTORY, ROBOT_JOINT_STATES, CAMERA_IMAGE, CAMERA_INFO)


def topic(name: str) -> Topic[Any]:
    """Look a topic up by name (with or without the ``avr/`` prefix)."""
    key = name if name.startswith(PREFIX) else PREFIX + name
    try:
        return BY_NAME[key]
    except KeyError:
        raise ValueError(f"unknown avr topic '{name}': known topics are {sorted(BY_NAME)}") from None


def create_publisher(node: Node, t: Topic[M], **kwargs: Any) -> Publisher:
    """``node.create_publisher`` with the topic's type, name and QoS (``kwargs`` go to rclpy as they are)."""
    return node.create_publisher(t.msg_type, t.name, t.qos, **kwargs)


def create_subscription(node: Node, t: Topic[M], callback: Callable[[M], None], **kwargs: Any) -> Subscription:
    """``node.create_subscription`` with the topic's type, name and subscriber QoS (:attr:`Topic.reader_qos`);
    ``callback`` gets each ``M`` message. On a :attr:`Topic.shared` topic the message is taken serialized and
    deserialized once per process: the subscribers of one process get the same message object (read it, never
    change it). ``raw=True`` (bytes to ``callback``) is passed through."""
    raw = bool(kwargs.pop("raw", False))
    if t.shared and not raw:
        return node.create_subscription(t.msg_type, t.name, _deserialized_once(node, t, callback), t.reader_qos, raw=True,
                                        **kwargs)
    return node.create_subscription(t.msg_type, t.name, callback, t.reader_qos, raw=raw, **kwargs)


#: per shared topic: the last message deserialized in this process and its bytes (one message per topic)
_last_shared: dict[str, tuple[bytes, Any]] = {}


def _deserialized_once(node: Node, t: Topic[M], callback: Callable[[M], None]) -> Callable[[bytes], None]:
    def on_serialized(data: bytes) -> None:
        last = _last_shared.get(t.name)
        if last is not None and last[0] == data:
            msg = last[1]
        else:
            try:
                msg = deserialize_message(data, t.msg_type)
            except Exception as err:  # noqa: BLE001 - bytes DDS would not deliver as this type: drop, say so
                node.get_logger().warning(f"{t.name}: a message of {len(data)} bytes is not a {t.type_name}: {err}; dropped",
                                      throttle_duration_sec=1.0)
                return
            _last_shared[t.name] = (bytes(data), msg)  # one assignment: safe for concurrent executor threads
        callback(msg)
    return on_serialized
