"""Arm joint positions (radians) <-> ``sensor_msgs/JointState`` in the arm base frame."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from sensor_msgs.msg import JointState

from .. import frames
from .checks import ConversionError, finite
from .stamps import StampLike, as_header


def joint_state_to_msg(names: Sequence[str], positions_rad: Sequence[float] | np.ndarray,
                       header: StampLike | None = None) -> JointState:
    """One position (radians) per named joint as JointState in ``avr_arm_base``."""
    joint_names = [str(n) for n in names]
    q = np.asarray(positions_rad, dtype=np.float64).reshape(-1)
    if q.shape != (len(joint_names),):
        raise ConversionError("position", f"must have one value per joint ({len(joint_names)}), got {q.shape}")
    if len(set(joint_names)) != len(joint_names) or not all(joint_names):
        raise ConversionError("name", f"joint names must be unique and non-empty, got {joint_names}")
    finite(q, "position")
    msg = JointState()
    msg.header = as_header(header, frames.BASE)
    msg.name = joint_names
    msg.position = q.tolist()
    return msg


def msg_to_joint_state(msg: JointState) -> tuple[tuple[str, ...], np.ndarray]:
    """(joint names, positions float64 in radians) of a JointState."""
    names = tuple(msg.name)
    q = np.asarray(msg.position, dtype=np.float64)
    if q.shape != (len(names),):
        raise ConversionError("position", f"must have one value per name ({len(names)}), got {q.size}")
    return names, finite(q, "position")
