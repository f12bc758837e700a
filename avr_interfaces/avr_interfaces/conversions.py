"""Every conversion between avr core values and the standard messages of the graph, both directions.

The public facade (``from avr_interfaces import conversions as cv``): it re-exports and defines nothing.
The conversions live by message family in :mod:`avr_interfaces.convert` (stamps, image, features,
geometry, joints, trajectory and camera info, markers, belief, classes; the shared checks and
:class:`ConversionError` in ``convert.checks``) and the JSON payloads of ``std_msgs/String`` topics in
:mod:`avr_interfaces.payloads` (``allowed_moves``: :mod:`avr_interfaces.convert.allowed_moves`; ``sim/placed``:
:mod:`avr_interfaces.convert.placement`).

The core speaks numpy and degrees; messages speak radians (REP 103). This package does not import
``avr_nodes``: beliefs go in as any :class:`BeliefLike` (``class_names``, ``classes``, ``poses`` in degrees,
``weights``; ``avr_nodes.core.types.Belief`` qualifies) and come out as :class:`BeliefData`, from which a
node builds the core ``Belief`` with its ``PoseSpace``.

Every decoder validates what it reads and raises :class:`ConversionError` naming the message field
that is wrong and what was expected.
"""
from __future__ import annotations

from .convert.allowed_moves import AllowedMoves
from .convert.belief import (
    CLASS_SHELL_STEP,
    EXACT_DEGREE_TOLERANCE_RAD,
    BeliefData,
    BeliefLike,
    belief_to_cloud,
    cloud_to_belief,
)
from .convert.checks import WEIGHT_SUM_TOLERANCE, ConversionError
from .convert.classes import CLASS_LABEL_PREFIX, class_probabilities_to_msg, msg_to_class_probabilities
from .convert.features import FEATURE_ENCODINGS, features_to_msg, msg_to_features
from .convert.geometry import move_to_msg, msg_to_move, pose_msg_to_viewpoint, viewpoint_to_pose_msg
from .convert.image import IMAGE_ENCODINGS, image_to_msg, msg_to_image
from .convert.joints import joint_state_to_msg, msg_to_joint_state
from .convert.markers import viewing_markers
from .convert.placement import Placement
from .convert.stamps import (
    MAX_SEC,
    NS_PER_S,
    Stamped,
    StampLike,
    header_from_dict,
    header_to_dict,
    make_header,
    ns_to_stamp,
    serialized_stamp_ns,
    stamp_to_ns,
)
from .convert.trajectory import (
    PinholeCamera,
    camera_info_to_msg,
    joint_trajectory_to_msg,
    msg_to_camera_info,
    msg_to_joint_trajectory,
)
from .convert.trajectory_points import TrajectoryPoints, msg_to_trajectory_points
from .payloads import (
    Decision,
    EpisodeStart,
    NodeError,
    NodeInfo,
    ResetRequest,
    Status,
    TravelReport,
    Verdict,
    stamp_of,
)

__all__ = [
    "ConversionError", "BeliefData", "ResetRequest", "Status", "Verdict", "Decision", "EpisodeStart", "NodeError",
    "TravelReport", "AllowedMoves", "Placement", "TrajectoryPoints", "msg_to_trajectory_points",
    "NodeInfo",
    "stamp_to_ns", "ns_to_stamp", "stamp_of", "serialized_stamp_ns", "make_header", "header_to_dict", "header_from_dict",
    "image_to_msg", "msg_to_image", "features_to_msg", "msg_to_features", "move_to_msg", "msg_to_move",
    "viewpoint_to_pose_msg", "pose_msg_to_viewpoint", "belief_to_cloud", "cloud_to_belief",
    "class_probabilities_to_msg", "msg_to_class_probabilities", "joint_state_to_msg", "msg_to_joint_state",
    "joint_trajectory_to_msg", "msg_to_joint_trajectory", "PinholeCamera", "camera_info_to_msg", "msg_to_camera_info",
    "viewing_markers",
    "IMAGE_ENCODINGS", "FEATURE_ENCODINGS", "CLASS_LABEL_PREFIX",
    "BeliefLike", "Stamped", "StampLike",
    "NS_PER_S", "MAX_SEC", "WEIGHT_SUM_TOLERANCE", "CLASS_SHELL_STEP", "EXACT_DEGREE_TOLERANCE_RAD",
]
