"""Coordinate frames of the avr graph (REP 103: x forward, y left, z up; angles in radians on the wire).

``WORLD``
    The simulator's fixed frame: origin on the table top, z up.
``OBJECT``
    Object-centred frame: origin at the centre of the object's base, z up, x along the object's
    azimuth 0. A viewpoint ``[azimuth, elevation]`` (degrees in the core) is the camera position
    ``r * (cos(el) cos(az), cos(el) sin(az), sin(el))`` in this frame, looking at the origin.
    Beliefs, pose estimates and the ground-truth camera pose are expressed here.
``CAMERA``
    Camera body frame (REP 103): x along the optical axis, y left, z up.
``CAMERA_OPTICAL``
    Camera optical frame (REP 103 ``_optical`` suffix): z along the optical axis, x right, y down.
    Images and the features computed from them carry this frame id.
``BASE``
    The arm's base link (joint states refer to the arm mounted here).
"""
from __future__ import annotations

WORLD = "world"
OBJECT = "avr_object"
CAMERA = "avr_camera"
CAMERA_OPTICAL = "avr_camera_optical"
BASE = "avr_arm_base"

ALL_FRAMES: tuple[str, ...] = (WORLD, OBJECT, CAMERA, CAMERA_OPTICAL, BASE)
