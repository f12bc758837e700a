"""``visualization_msgs/MarkerArray`` of the viewing: the view hemisphere, the camera's path so far, the next
planned viewpoint and the camera's path along a planned trajectory, all in ``avr_object`` (for RViz / Foxglove;
the belief cloud is ``avr/belief``)."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from .. import frames
from .checks import ConversionError, finite
from .stamps import StampLike, as_header

NAMESPACE = "avr"
HEMISPHERE, PATH, NEXT, TRAJECTORY = 0, 1, 2, 3  # marker ids


def _xyz(viewpoint_deg: Sequence[float] | np.ndarray, radius: float, elevation_deg: float) -> Point:
    v = np.asarray(viewpoint_deg, dtype=np.float64).reshape(-1)
    a = np.radians(v[0])
    e = np.radians(v[1] if v.size > 1 else elevation_deg)
    return Point(x=float(radius * np.cos(e) * np.cos(a)), y=float(radius * np.cos(e) * np.sin(a)),
                 z=float(radius * np.sin(e)))


def _marker(mid: int, kind: int, header: StampLike | None, rgba: tuple[float, float, float, float],
            scale: float) -> Marker:
    m = Marker()
    m.header = as_header(header, frames.OBJECT)
    m.ns, m.id, m.type, m.action = NAMESPACE, mid, kind, Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = float(scale)
    m.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
    return m


def viewing_markers(path_deg: Sequence[Sequence[float] | np.ndarray] | np.ndarray,
                    next_deg: Sequence[float] | np.ndarray | None,
                    radius: float, header: StampLike | None = None, elevation_deg: float = 0.0,
                    elevation_range: tuple[float, float] = (10.0, 80.0)) -> MarkerArray:
    """The hemisphere (points on a 10-degree grid of the band), the camera's path (a line through the viewpoints
    reached so far, degrees) and the next planned viewpoint (a sphere; none: deleted), radius in metres.
    A 1-D viewpoint ``[azimuth]`` is drawn at ``elevation_deg``."""
    if not (np.isfinite(radius) and radius > 0):
        raise ConversionError("radius", f"must be a positive distance in metres, got {radius}")
    path = [finite(np.asarray(p, dtype=np.float64).reshape(-1), "path") for p in path_deg]
    sphere = _marker(HEMISPHERE, Marker.POINTS, header, (0.6, 0.6, 0.6, 0.4), radius * 0.01)
    lo, hi = elevation_range
    sphere.points = [_xyz([a, e], radius, 0.0) for e in np.arange(lo, hi + 1e-9, 10.0)
                     for a in np.arange(0.0, 360.0, 10.0)]
    line = _marker(PATH, Marker.LINE_STRIP, header, (0.1, 0.4, 1.0, 1.0), radius * 0.01)
    line.points = [_xyz(p, radius, elevation_deg) for p in path]
    nxt = _marker(NEXT, Marker.SPHERE, header, (1.0, 0.5, 0.0, 1.0), radius * 0.05)
    if next_deg is None:
        nxt.action = Marker.DELETE
    else:
        nxt.pose.position = _xyz(finite(np.asarray(next_deg, dtype=np.float64).reshape(-1), "next"), radius,
                                 elevation_deg)
    out = MarkerArray()
    out.markers = [sphere, line, nxt]
    return out


def trajectory_markers(camera_xyz: Sequence[Sequence[float]] | np.ndarray, header: StampLike | None = None,
                       width: float = 0.004) -> MarkerArray:
    """The camera's path along a planned trajectory: a line strip (id ``TRAJECTORY``) through the camera positions
    (N, 3), metres in ``avr_object`` (forward kinematics of the trajectory's points); ``width`` in metres. No
    points: the marker is deleted."""
    pts = finite(np.asarray(camera_xyz, dtype=np.float64).reshape(-1, 3), "camera_xyz")
    if not (np.isfinite(width) and width > 0):
        raise ConversionError("width", f"must be a positive line width in metres, got {width}")
    line = _marker(TRAJECTORY, Marker.LINE_STRIP, header, (0.1, 0.9, 0.3, 1.0), width)
    if len(pts) == 0:
        line.action = Marker.DELETE
    line.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in pts]
    out = MarkerArray()
    out.markers = [line]
    return out
