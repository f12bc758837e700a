"""The stage shared by the model-view renderer and the full simulator. ROS-free.

World frame: origin at the centre of the round table top (z up, the top surface at z = 0), which is
also the turntable axis. The object stands on the turntable; its yaw (turntable angle) rotates the
object frame about z. The hemisphere centre is ``(0, 0, object_set.centre_height)``.

A viewpoint (azimuth a, elevation e, radius r) in the object frame puts the camera at
``centre + r * (cos e cos a, cos e sin a, sin e)`` in the object frame, looking at the centre with the
image "up" toward +z. The round, uniformly coloured table top, a headlight at the camera and
backgrounds that are either fixed in the object frame (the mat) or in the camera frame (backdrop,
distractors) make the image depend on the relative pose only: rotating the turntable by d and the
camera by d about z gives the same image.
"""
from __future__ import annotations

import os
from collections.abc import Sequence

import cv2
import numpy as np
import pybullet as p

from avr_nodes.core.kinematics import spherical_offset
from avr_nodes.core.scenario import BACKGROUNDS

from . import assets
from .objects import ObjectSet

TABLE_RADIUS = 1.0  # m
TABLE_THICKNESS = 0.03
TABLE_RGBA = (0.55, 0.55, 0.57, 1.0)
NEAR, FAR = 0.02, 4.0
PARKED = (0.0, 0.0, -60.0)  # objects not in use wait here, beyond the far plane below the table
ENCODINGS = ("mono8", "rgb8")
SHIFT_REFERENCE_PX = 256  # object_shift_px is given at this resolution and scaled with the image width




def finish_image(rgb: np.ndarray, encoding: str, noise_sigma: float, rng: np.random.Generator | None) -> np.ndarray:
    """RGB uint8 -> the requested encoding, plus Gaussian grey-level noise (sigma, clipped to [0, 255])."""
    out = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY) if encoding == "mono8" else np.ascontiguousarray(rgb)
    if noise_sigma > 0.0:
        if rng is None:
            raise ValueError("image noise needs a numpy Generator")
        noise = np.asarray(rng.normal(0.0, noise_sigma, out.shape), dtype=np.float32)
        noisy = out.astype(np.float32) + noise
        out = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
    return out


def check_render_settings(width: int, height: int, fov_deg: float, encoding: str, noise_sigma: float,
                          background: str) -> None:
    if not (isinstance(width, int | np.integer) and isinstance(height, int | np.integer)
            and 8 <= width <= 2048 and 8 <= height <= 2048):
        raise ValueError(f"width and height must be integers in [8, 2048] pixels, got {width}x{height}")
    if not (np.isfinite(fov_deg) and 5.0 <= fov_deg <= 120.0):
        raise ValueError(f"fov_deg must lie in [5, 120] degrees, got {fov_deg}")
    if encoding not in ENCODINGS:
        raise ValueError(f"encoding must be one of {ENCODINGS}, got {encoding!r}")
    if not (np.isfinite(noise_sigma) and noise_sigma >= 0.0):
        raise ValueError(f"image_noise_sigma must be >= 0 grey levels, got {noise_sigma}")
    if background not in BACKGROUNDS:
        raise ValueError(f"background must be one of {BACKGROUNDS}, got {background!r}")


class Stage:
    """Table top, turntable object and background in one pybullet client; renders a pinhole camera."""

    def __init__(self, client: int, object_set: ObjectSet, background: str = "uniform", background_seed: int = 0,
                 cache_dir: str | os.PathLike[str] | None = None, table_legs: bool = False) -> None:
        if background not in BACKGROUNDS:
            raise ValueError(f"background must be one of {BACKGROUNDS}, got {background!r}")
        self.client = client
        self.object_set = object_set
        self.background = background
        self.cache_dir = assets.resolve_cache_dir(cache_dir)
        self.centre = np.array([0.0, 0.0, object_set.centre_height])
        self.yaw_deg = 0.0
        self._bodies: dict[str, int] = {}
        self.current: str | None = None
        c = client
        top = p.createVisualShape(p.GEOM_CYLINDER, radius=TABLE_RADIUS, length=TABLE_THICKNESS,
                                  rgbaColor=list(TABLE_RGBA), physicsClientId=c)
        col = p.createCollisionShape(p.GEOM_CYLINDER, radius=TABLE_RADIUS, height=TABLE_THICKNESS, physicsClientId=c)
        self.table = p.createMultiBody(0.0, col, top, basePosition=[0, 0, -TABLE_THICKNESS / 2], physicsClientId=c)
        if table_legs:
            leg = p.createVisualShape(p.GEOM_CYLINDER, radius=0.08, length=0.7, rgbaColor=[0.3, 0.3, 0.32, 1],
                                      physicsClientId=c)
            foot = p.createVisualShape(p.GEOM_CYLINDER, radius=0.45, length=0.03, rgbaColor=[0.3, 0.3, 0.32, 1],
                                       physicsClientId=c)
            self.legs = [p.createMultiBody(0.0, -1, leg, basePosition=[0, 0, -0.38], physicsClientId=c),
                         p.createMultiBody(0.0, -1, foot, basePosition=[0, 0, -0.73], physicsClientId=c)]
        self._mat: int | None = None
        self._backdrop: int | None = None
        # (body, [right, up (fractions of the half view), depth behind the centre (m), roll, pitch, yaw, size (m)])
        self._distractors: list[tuple[int, np.ndarray]] = []
        if background != "uniform":
            self._build_background(background, int(background_seed))

    # ------------------------------------------------------------------ background
    def _textured_quad(self, size: float, texture: str) -> int:
        quad = assets.quad_mesh_path(self.cache_dir)
        vid = p.createVisualShape(p.GEOM_MESH, fileName=str(quad), meshScale=[size, size, 1], rgbaColor=[1, 1, 1, 1],
                                  physicsClientId=self.client)
        body = p.createMultiBody(0.0, -1, vid, physicsClientId=self.client)
        tid = p.loadTexture(texture, physicsClientId=self.client)
        p.changeVisualShape(body, -1, textureUniqueId=tid, physicsClientId=self.client)
        return body

    def _build_background(self, kind: str, seed: int) -> None:
        rng = np.random.default_rng([seed, BACKGROUNDS.index(kind)])
        tex = str(assets.clutter_texture_path(self.cache_dir, kind, seed))
        self._mat = self._textured_quad(0.8 if kind == "heavy" else 0.6, tex)
        self._mat_height = 0.003  # above the table top: closer z-fights in the tiny renderer
        self._backdrop = self._textured_quad(2.0, tex)
        n = 4 if kind == "mild" else 12
        for _ in range(n):
            colour = [*rng.uniform(0.1, 1.0, 3).tolist(), 1.0]
            if kind == "mild":  # muted, off-centre
                colour = [0.4 + 0.35 * x for x in colour[:3]] + [1.0]
            size = float(rng.uniform(0.015, 0.05 if kind == "mild" else 0.07))
            shape = int(rng.integers(0, 3))
            if shape == 0:
                vid = p.createVisualShape(p.GEOM_BOX, halfExtents=(rng.uniform(0.4, 1.0, 3) * size).tolist(),
                                          rgbaColor=colour, physicsClientId=self.client)
            elif shape == 1:
                vid = p.createVisualShape(p.GEOM_SPHERE, radius=size, rgbaColor=colour, physicsClientId=self.client)
            else:
                vid = p.createVisualShape(p.GEOM_CYLINDER, radius=size * 0.6, length=size * 2.5, rgbaColor=colour,
                                          physicsClientId=self.client)
            body = p.createMultiBody(0.0, -1, vid, physicsClientId=self.client)
            # right, up in units of the half field of view at that depth; depth behind the centre (m)
            if kind == "mild":
                side = rng.choice([-1.0, 1.0])
                right, up = side * rng.uniform(0.45, 0.9), rng.uniform(-0.6, 0.8)
            else:
                right, up = rng.uniform(-0.9, 0.9), rng.uniform(-0.7, 0.9)
            depth = rng.uniform(0.12, 0.4)
            self._distractors.append((body, np.array([right, up, depth, *rng.uniform(-np.pi, np.pi, 3), size])))

    def _place_background(self, eye: np.ndarray, target: np.ndarray, up: np.ndarray, fov_deg: float, aspect: float) -> None:
        if self._backdrop is None:
            return
        fwd = target - eye
        dist = float(np.linalg.norm(fwd))
        fwd = fwd / dist
        right = np.cross(fwd, up)
        right /= np.linalg.norm(right)
        cam_up = np.cross(right, fwd)
        # backdrop: a plane facing the camera, 0.45 m behind the centre, filling the view
        depth = dist + 0.45
        rot = np.column_stack([right, cam_up, -fwd])  # quad x, y, normal (+z faces the camera)
        quat = _matrix_to_quat(rot)
        # the 2 m quad covers the view for depth * tan(fov / 2) * aspect < 1 m
        p.resetBasePositionAndOrientation(self._backdrop, (eye + fwd * depth).tolist(), quat,
                                          physicsClientId=self.client)
        tan_h = np.tan(np.radians(fov_deg) / 2)
        for body, off in self._distractors:
            # the ray through the distractor's image location; it stands where the ray meets the table
            # (or floats at its depth when the ray passes above the table), always behind the centre
            ray = fwd + right * off[0] * tan_h * aspect + cam_up * off[1] * tan_h
            t = dist + off[2]
            if ray[2] < -1e-6:
                t = min(t, (off[6] - eye[2]) / ray[2])
            if t < dist + 0.06:
                p.resetBasePositionAndOrientation(body, PARKED, [0, 0, 0, 1], physicsClientId=self.client)
                continue
            p.resetBasePositionAndOrientation(body, (eye + ray * t).tolist(),
                                              p.getQuaternionFromEuler(off[3:6].tolist()), physicsClientId=self.client)

    # ------------------------------------------------------------------ object
    def set_object(self, class_name: str) -> int:
        """Put ``class_name`` on the turntable (loading it once); park the others out of view."""
        self.object_set.check_class(class_name)
        if class_name not in self._bodies:
            self._bodies[class_name] = self.object_set.load(self.client, class_name, self.cache_dir)
        for name, body in self._bodies.items():
            if name != class_name:
                p.resetBasePositionAndOrientation(body, PARKED, [0, 0, 0, 1], physicsClientId=self.client)
        self.current = class_name
        self.set_yaw(self.yaw_deg)
        return self._bodies[class_name]

    @property
    def object_body(self) -> int:
        if self.current is None:
            raise RuntimeError("no object on the turntable: call set_object first")
        return self._bodies[self.current]

    def set_yaw(self, yaw_deg: float) -> None:
        """Turn the turntable (object and mat) to ``yaw_deg`` about +z."""
        self.yaw_deg = float(np.mod(yaw_deg, 360.0))
        q = p.getQuaternionFromEuler([0, 0, np.radians(self.yaw_deg)])
        if self.current is not None:
            p.resetBasePositionAndOrientation(self._bodies[self.current], [0, 0, 0], q, physicsClientId=self.client)
        if self._mat is not None:
            p.resetBasePositionAndOrientation(self._mat, [0, 0, self._mat_height], q, physicsClientId=self.client)

    def world_viewpoint(self, azimuth_deg: float, elevation_deg: float, radius: float) -> np.ndarray:
        """World position of the object-frame viewpoint (azimuth, elevation, radius) at the current yaw."""
        return self.centre + spherical_offset(azimuth_deg + self.yaw_deg, elevation_deg, radius)

    # ------------------------------------------------------------------ camera
    def render_rgb(self, eye: Sequence[float] | np.ndarray, target: Sequence[float] | np.ndarray,
                   up: Sequence[float] | np.ndarray, width: int, height: int,
                   fov_deg: float, shift_px: tuple[float, float] = (0.0, 0.0),
                   segmentation: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """Render RGB (H, W, 3) uint8 (and the segmentation mask of body ids when asked) from a pinhole camera.

        ``shift_px`` moves the object in the image by (dx right, dy down) pixels by translating the camera.
        """
        eye_a, target_a, up_a = (np.asarray(v, np.float64) for v in (eye, target, up))
        fwd = target_a - eye_a
        dist = float(np.linalg.norm(fwd))
        fwd /= dist
        if shift_px[0] or shift_px[1]:
            right = np.cross(fwd, up_a)
            right /= np.linalg.norm(right)
            cam_up = np.cross(right, fwd)
            pix = 2.0 * dist * np.tan(np.radians(fov_deg) / 2) / height
            delta = -right * shift_px[0] * pix + cam_up * shift_px[1] * pix
            eye_a, target_a = eye_a + delta, target_a + delta
        self._place_background(eye_a, target_a, up_a, fov_deg, width / height)
        view = p.computeViewMatrix(eye_a.tolist(), target_a.tolist(), up_a.tolist(), physicsClientId=self.client)
        proj = p.computeProjectionMatrixFOV(fov_deg, width / height, NEAR, FAR, physicsClientId=self.client)
        light = (eye_a - target_a) / dist + np.array([0.0, 0.0, 0.6])
        flags = 0 if segmentation else p.ER_NO_SEGMENTATION_MASK
        _, _, rgba, _, seg = p.getCameraImage(
            width, height, view, proj, lightDirection=light.tolist(), lightColor=[1, 1, 1], lightDistance=2.0,
            shadow=0, lightAmbientCoeff=0.55, lightDiffuseCoeff=0.5, lightSpecularCoeff=0.05,
            renderer=p.ER_TINY_RENDERER, flags=flags, physicsClientId=self.client)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[..., :3].copy()
        mask = np.asarray(seg, dtype=np.int32).reshape(height, width) if segmentation else None
        return rgb, mask


def _matrix_to_quat(rot: np.ndarray) -> list[float]:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(rot).as_quat().tolist()  # x, y, z, w like pybullet
