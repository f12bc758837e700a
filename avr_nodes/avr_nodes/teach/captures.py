"""The captures of a bag: (class, reached viewpoint, image) for every image with a camera pose of the same stamp.

The class of a capture is the ``object`` of the latest ``avr/sim/reset`` at or before its stamp (the request that
put that object in front of the camera: the planner's, ``teach``'s, or a driver's). Bags of ``teach``, of the
planner and of ``python -m avr_nodes.bags.recorder`` all qualify. Errors (a missing topic, a truncated bag) are
``avr_nodes.bags.layout.BagError`` naming the file and the topic.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Image
from std_msgs.msg import String

from avr_interfaces import conversions as cv
from avr_interfaces import topics

from ..bags.layout import BagError
from ..bags.reader import open_bag, read_messages

__all__ = ["Capture", "bag_parts", "read_all", "read_captures"]

NEEDED = (topics.SIM_RESET, topics.IMAGE, topics.CAMERA_POSE)


@dataclass(frozen=True)
class Capture:
    """One recorded view: the class on the turntable, the viewpoint the camera reached (degrees), the image."""

    class_name: str
    pose: np.ndarray
    image: np.ndarray
    stamp: int  # ns of the capture's header stamp
    radius: float = float("nan")  # m, the camera's distance from the object frame's origin


def _stamp(header: object) -> int:
    st = header.stamp  # type: ignore[attr-defined]
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def read_captures(bag: str | Path, dims: int) -> list[Capture]:
    """The captures of one bag (``dims``: the scenario's pose dimension), in stamp order."""
    path = Path(bag)
    info = open_bag(path)
    names = {"/" + t.name: t for t in NEEDED}
    missing = [n for n in names if n not in info.topics]
    if missing:
        raise BagError(f"bag {path}: topic(s) {', '.join(missing)} missing (it has {sorted(info.topics)}); record "
                       "with teach (or the planner) so that resets, images and camera poses are in the bag")
    resets: list[tuple[int, str]] = []
    images: dict[int, np.ndarray] = {}
    poses: dict[int, np.ndarray] = {}
    radii: dict[int, float] = {}
    for msg in read_messages(path, list(names)):
        if msg.topic == "/" + topics.SIM_RESET.name:
            req = cv.ResetRequest.from_msg(deserialize_message(msg.data, String))
            resets.append((_stamp(req.header), req.object))
        elif msg.topic == "/" + topics.IMAGE.name:
            im = deserialize_message(msg.data, Image)
            images[_stamp(im.header)] = cv.msg_to_image(im)
        else:
            ps = deserialize_message(msg.data, PoseStamped)
            poses[_stamp(ps.header)] = cv.pose_msg_to_viewpoint(ps, dims)
            p = ps.pose.position
            radii[_stamp(ps.header)] = float(np.linalg.norm([p.x, p.y, p.z]))
    resets.sort()
    out: list[Capture] = []
    for stamp in sorted(set(images) & set(poses)):
        owner = [name for s, name in resets if s <= stamp]
        if owner:
            out.append(Capture(owner[-1], poses[stamp], images[stamp], stamp, radii[stamp]))
    return out


def bag_parts(path: str | Path, recover: Callable[[Path], object] | None = None) -> list[Path]:
    """The bags of ``path``: itself when it is a bag (``metadata.yaml``), else its ``part-*`` bags (``teach``'s
    parts, in order). A part without ``metadata.yaml`` (its run was killed) is recovered into
    ``<part>_recovered`` by ``recover`` (``bags.recovery.recover_bag``) and that is used; without ``recover`` it
    is skipped unless recovered before."""
    path = Path(path)
    if (path / "metadata.yaml").is_file():
        return [path]
    if not path.is_dir():
        return []
    out: list[Path] = []
    for part in sorted(p for p in path.iterdir() if p.is_dir() and p.name.startswith("part-")
                       and not p.name.endswith("_recovered")):
        rescued = part.with_name(part.name + "_recovered")
        if (part / "metadata.yaml").is_file():
            out.append(part)
        elif rescued.is_dir() or (recover is not None and any(part.glob("*.mcap"))):
            if not rescued.is_dir() and recover is not None:
                recover(part)
            out.append(rescued)
    return out


def read_all(bags: Iterable[str | Path], dims: int) -> list[Capture]:
    """The captures of several bags (e.g. one per class; a ``teach`` directory: every part)."""
    from ..bags.recovery import recover_bag

    captures: list[Capture] = []
    for bag in bags:
        parts = bag_parts(bag, recover=recover_bag)
        if not parts:
            raise BagError(f"{bag} is neither a bag (metadata.yaml) nor a teach directory of part-* bags")
        for part in parts:
            captures.extend(read_captures(part, dims))
    return captures
