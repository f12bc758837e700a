"""Kinematics of an arm from its URDF (pinocchio), with or without a turntable: forward kinematics of the camera,
damped least squares inverse kinematics with joint limits (and, given a contacts function, collision-free), the
viewpoint reached, the nearest reachable viewpoint. ROS-free.

The arm is whatever the configuration file (``core.arm_config``) names: the URDF gives the joints, their limits
and the chain; the camera optical frame (z forward, x right, y down) is a fixed mount on the tool link. The
workcell frame has its origin on the object's vertical axis (the turntable axis when there is one) at the table
top (z up); the object frame turns with the turntable (yaw psi about z). A viewpoint (azimuth a, elevation e,
radius r) puts the camera at ``centre + r (cos e cos a, cos e sin a, sin e)`` in the object frame, looking at the
hemisphere centre with the image up toward +z (docs/graph.md, Frames).

IK (``ArmKinematics.solve``): ``dq = J^T (J J^T + lambda^2 I)^-1 e`` on the 6-D tool error (position, rotation
vector), each step clamped to the joint limits, from the previous solution, then from mid-range and seeded
random starts; accepted when forward kinematics puts the camera within the configured tolerances and (with a
``contacts`` function, e.g. ``core.collision.CollisionChecker.contacts``) the configuration touches nothing: a
solution in collision is no solution, the next start is tried.

``reach`` with a turntable: the arm serves camera azimuths in its sector; a target outside turns the turntable so
that the camera goes back to the sector's home azimuth. Without one the target is a cell view: one outside the
configuration's reachable views (``ArmConfig.view_limits``) goes to the nearest allowed view. Targets outside the
reachability map (elevations, radii) go to its nearest edge. A target the IK cannot reach (within the limits,
collision-free) goes to the nearest view that it reaches (``nearby_reaches``: views ``ik.fallback_step_deg``
apart on the sphere, nearest first, at most ``ik.fallback_views``), and, without a contacts function, to the best
pose it found. ``Reach.note`` says why the camera went elsewhere; ``Reach.reached`` is from forward kinematics.
With a turntable and no contacts function a target the IK cannot reach goes straight to the best pose found (no
nearby views are tried).
"""
from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from .arm_config import ArmConfig
from .views import ViewLimits

if TYPE_CHECKING:  # pinocchio is imported when an ArmKinematics is built (it takes ~0.3 s)
    import pinocchio

#: the contacts of an arm configuration ([] = collision-free), e.g. ``core.collision.CollisionChecker.contacts``
Contacts = Callable[[np.ndarray], Sequence[str]]


class IKFailed(RuntimeError):
    """No joint configuration within the joint limits puts the camera within the tolerances of the target."""


class NoSafeView(IKFailed):
    """Neither the target view nor any view near it is reachable within the joint limits without a contact."""


def sphere_angle_deg(az1: np.ndarray | float, el1: np.ndarray | float, az2: np.ndarray | float,
                     el2: np.ndarray | float) -> np.ndarray:
    """The angle between viewing directions (azimuth, elevation in degrees) on the sphere, degrees."""
    a1, e1, a2, e2 = (np.radians(np.asarray(v, np.float64)) for v in (az1, el1, az2, el2))
    c = np.sin(e1) * np.sin(e2) + np.cos(e1) * np.cos(e2) * np.cos(a1 - a2)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def spherical_offset(azimuth_deg: float, elevation_deg: float, radius: float) -> np.ndarray:
    """The camera position of a viewpoint relative to the hemisphere centre (object frame)."""
    a, e = np.radians(azimuth_deg), np.radians(elevation_deg)
    return radius * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def move_duration(q_from: np.ndarray, q_to: np.ndarray, turntable_from: float, turntable_to: float,
                  velocity_limits: np.ndarray, turntable_velocity: float) -> float:
    """Seconds for a joint-space move at ``velocity_limits`` (rad/s per arm joint) and ``turntable_velocity``
    (rad/s; the turntable the short way): the slowest joint decides."""
    arm = np.abs(np.asarray(q_to) - np.asarray(q_from)) / np.asarray(velocity_limits)
    dt = abs(float(np.arctan2(np.sin(turntable_to - turntable_from), np.cos(turntable_to - turntable_from))))
    return float(max(np.max(arm, initial=0.0), dt / float(turntable_velocity)))


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The optical-frame rotation (columns x right, y down, z forward) looking from ``eye`` at ``target``, image
    up toward +z; ValueError for a vertical optical axis."""
    f = np.asarray(target, np.float64) - np.asarray(eye, np.float64)
    f /= np.linalg.norm(f)
    r = np.cross(f, [0.0, 0.0, 1.0])
    n = np.linalg.norm(r)
    if n < 1e-9:
        raise ValueError("the optical axis is vertical: elevation 90 degrees is not supported")
    r /= n
    return np.column_stack([r, np.cross(f, r), f])


def viewpoint_of(position: np.ndarray, centre: np.ndarray, yaw_deg: float) -> tuple[float, float, float]:
    """(azimuth, elevation, radius) of a workcell camera position in the object frame (turntable at ``yaw_deg``)."""
    d = np.asarray(position, np.float64) - np.asarray(centre, np.float64)
    r = float(np.linalg.norm(d))
    az = float(np.mod(np.degrees(np.arctan2(d[1], d[0])) - yaw_deg, 360.0))
    el = float(np.degrees(np.arcsin(np.clip(d[2] / r, -1.0, 1.0))))
    return az, el, r


@dataclass(frozen=True)
class Reach:
    """What ``ArmKinematics.reach`` decided: arm joints, turntable angle (0 without a turntable), the viewpoint
    asked for and the one reached (object frame, from forward kinematics; without a turntable the cell view), and
    why they differ (``note``: '' when the target was reached). ``commanded``: the workcell view (azimuth,
    elevation, radius) the IK solved for (after the limits and any nearest-view replacement)."""

    q: np.ndarray  # arm joints, rad (the configuration's order)
    turntable_rad: float
    target: tuple[float, float, float]  # azimuth, elevation (deg), radius (m)
    reached: tuple[float, float, float]
    note: str = ""
    has_turntable: bool = True
    commanded: tuple[float, float, float] | None = None

    @property
    def exact(self) -> bool:
        return not self.note

    @property
    def positions(self) -> np.ndarray:
        """Arm joints then the turntable (if there is one): the order of ``ArmConfig.joint_names``."""
        return np.append(self.q, self.turntable_rad) if self.has_turntable else np.array(self.q, np.float64)


class ArmKinematics:
    """The arm of ``config``: ``camera_pose(q)``, ``solve(position, rotation, q_start)``, ``reach(...)``."""

    def __init__(self, config: ArmConfig) -> None:
        import pinocchio as pin

        self.config = config
        full = pin.buildModelFromUrdf(str(config.urdf))
        names = list(full.names)
        unknown = [j for j in (*config.arm_joints, *config.locked_joints) if j not in names]
        if unknown:
            raise ValueError(f"joints {unknown} are not in {config.urdf} (it has {names[1:]}); fix {config.source}")
        q_ref = pin.neutral(full)
        for name, value in config.locked_joints.items():
            q_ref[full.joints[full.getJointId(name)].idx_q] = value
        lock = [full.getJointId(n) for n in names[1:] if n not in config.arm_joints]
        # kept for geometry built on the same reduction (core.collision: the URDF's collision meshes)
        self.full_model: pinocchio.Model = full
        self.locked_joint_ids: list[int] = lock
        self.reference_q: np.ndarray = np.asarray(q_ref, np.float64)
        self.model: pinocchio.Model = pin.buildReducedModel(full, lock, q_ref) if lock else full
        if list(self.model.names[1:]) != list(config.arm_joints):
            raise ValueError(f"arm_joints must list the URDF's movable joints in chain order: "
                             f"{list(self.model.names[1:])}; fix {config.source}")
        if not self.model.existFrame(config.tool_link):
            raise ValueError(f"tool_link {config.tool_link!r} is not a link of {config.urdf}; fix {config.source}")
        tool = self.model.frames[self.model.getFrameId(config.tool_link)]
        mount = pin.SE3(Rotation.from_euler("xyz", config.camera_rpy_deg, degrees=True).as_matrix(),
                        np.asarray(config.camera_xyz, np.float64))
        self.camera_frame = self.model.addFrame(
            pin.Frame("avr_camera_optical", tool.parentJoint, self.model.getFrameId(config.tool_link),
                      tool.placement * mount, pin.FrameType.OP_FRAME))
        self.data = self.model.createData()
        self._pin = pin
        self.lower = np.asarray(self.model.lowerPositionLimit, np.float64)
        self.upper = np.asarray(self.model.upperPositionLimit, np.float64)
        self.velocity_limits = np.asarray(self.model.velocityLimit, np.float64) * config.velocity_scale
        yaw = np.radians(config.base_yaw_deg)
        self.base_rotation = Rotation.from_euler("z", yaw).as_matrix()
        self.base_position = np.asarray(config.base_xyz, np.float64)
        self.centre = np.array([0.0, 0.0, config.centre_height])
        ik = config.ik
        rng = np.random.default_rng(ik.seed)
        inner_lo, inner_hi = self.lower + 1e-4, self.upper - 1e-4
        self._starts = [(inner_lo + inner_hi) / 2] + [rng.uniform(inner_lo, inner_hi) for _ in range(ik.restarts)]
        #: the cell views the arm may visit (every one with a turntable)
        self.limits: ViewLimits = config.view_limits()
        home_start = np.asarray(ik.home_start_rad, np.float64) if ik.home_start_rad else None
        self.home_q = self.solve(*self._look(config.home_azimuth_deg, config.home_elevation_deg,
                                             float(np.mean(config.reach_radius))), home_start)

    # ------------------------------------------------------------------ forward kinematics
    def camera_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Workcell position (3,) and rotation (3, 3) of the camera optical frame at arm joints ``q`` (rad)."""
        pin = self._pin
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, np.float64))
        m = self.data.oMf[self.camera_frame]
        return self.base_position + self.base_rotation @ m.translation, self.base_rotation @ m.rotation

    def viewpoint(self, q: np.ndarray, turntable_rad: float) -> tuple[float, float, float]:
        """(azimuth, elevation, radius) the camera sees the object from, at arm joints ``q`` and the turntable
        (without a turntable: 0, the cell view)."""
        pos, _ = self.camera_pose(q)
        return viewpoint_of(pos, self.centre, float(np.degrees(turntable_rad)))

    def cell_view(self, q: np.ndarray) -> tuple[float, float, float]:
        """(azimuth, elevation, radius) of the camera in the workcell frame at arm joints ``q``."""
        return self.viewpoint(q, 0.0)

    def within_limits(self, q: np.ndarray, tolerance: float = 0.0) -> list[str]:
        """The arm joints outside their URDF limits (by more than ``tolerance`` rad), as 'name q (lo, hi)'."""
        q = np.asarray(q, np.float64)
        bad = (q < self.lower - tolerance) | (q > self.upper + tolerance)
        return [f"{n} at {q[i]:.4f} rad outside [{self.lower[i]:.4f}, {self.upper[i]:.4f}]"
                for i, n in enumerate(self.config.arm_joints) if bad[i]]

    # ------------------------------------------------------------------ inverse kinematics
    def _look(self, world_azimuth_deg: float, elevation_deg: float, radius: float) -> tuple[np.ndarray, np.ndarray]:
        eye = self.centre + spherical_offset(world_azimuth_deg, elevation_deg, radius)
        return eye, look_at(eye, self.centre)

    def _errors(self, q: np.ndarray, tp: np.ndarray, tr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pos, rot = self.camera_pose(q)
        return tp - pos, Rotation.from_matrix(tr @ rot.T).as_rotvec()

    def _descend(self, q: np.ndarray, tp: np.ndarray, tr: np.ndarray) -> np.ndarray:
        pin, ik = self._pin, self.config.ik
        lam2 = ik.damping ** 2
        lo, hi = self.lower + 1e-4, self.upper - 1e-4
        conv_a = np.radians(ik.converge_angle_deg)
        for _ in range(ik.max_iterations):
            e_p, e_o = self._errors(q, tp, tr)
            if np.linalg.norm(e_p) < ik.converge_position and np.linalg.norm(e_o) < conv_a:
                break
            jac = pin.computeFrameJacobian(self.model, self.data, q, self.camera_frame, pin.LOCAL_WORLD_ALIGNED)
            rb = self.base_rotation
            jac = np.vstack([rb @ jac[:3], rb @ jac[3:]])  # base axes -> workcell axes
            step = jac.T @ np.linalg.solve(jac @ jac.T + lam2 * np.eye(6), np.concatenate([e_p, e_o]))
            norm = np.linalg.norm(step)
            if norm > 0.3:
                step *= 0.3 / norm
            q = np.clip(q + step, lo, hi)
        return q

    def solve(self, position: np.ndarray, rotation: np.ndarray, q_start: np.ndarray | None = None,
              best_effort: bool = False, contacts: Contacts | None = None) -> np.ndarray:
        """Arm joints (inside the limits) that put the camera at ``position`` / ``rotation`` (workcell); from
        ``q_start``, then the other starts. With ``contacts`` a solution that touches something is rejected (the
        next start is tried). IKFailed names the target (and the contacts of the rejected solutions), unless
        ``best_effort`` (then the configuration closest to it; with ``contacts`` a collision-free one only)."""
        tp, tr = np.asarray(position, np.float64), np.asarray(rotation, np.float64)
        if tp.shape != (3,) or tr.shape != (3, 3) or not (np.all(np.isfinite(tp)) and np.all(np.isfinite(tr))):
            raise ValueError(f"IK target must be a finite position (3,) and rotation (3, 3), got {tp.shape}, {tr.shape}")
        ik = self.config.ik
        starts = ([np.clip(np.asarray(q_start, np.float64), self.lower, self.upper)] if q_start is not None else [])
        best: tuple[float, np.ndarray] | None = None
        rejected: list[Sequence[str]] = []
        for q0 in [*starts, *self._starts]:
            q = self._descend(q0.copy(), tp, tr)
            e_p, e_o = self._errors(q, tp, tr)
            pe, ae = float(np.linalg.norm(e_p)), float(np.degrees(np.linalg.norm(e_o)))
            if pe <= ik.position_tol and ae <= ik.angle_tol_deg:
                hit = contacts(q) if contacts is not None else ()
                if not hit:
                    return q
                rejected.append(hit)
                continue
            if best_effort and contacts is not None and contacts(q):
                continue
            if best is None or pe + ae / 100.0 < best[0]:
                best = (pe + ae / 100.0, q)
        if best_effort and best is not None:
            return best[1]
        why = ""
        if rejected:
            first = ", ".join(rejected[0])
            why = f"; {len(rejected)} solution(s) inside the limits touch something (the first: {first})"
        raise IKFailed(f"the arm cannot put the camera at {np.round(tp, 4).tolist()} m (optical axis "
                       f"{np.round(tr[:, 2], 3).tolist()}) within {ik.position_tol * 100:g} cm / {ik.angle_tol_deg:g} "
                       f"deg inside its joint limits{' without a contact' if contacts is not None else ''} "
                       f"({len(starts) + len(self._starts)} starts){why}")

    def in_sector(self, world_azimuth_deg: float) -> bool:
        lo, hi = self.config.arm_sector_deg
        return lo - 1e-9 <= float(np.mod(world_azimuth_deg, 360.0)) <= hi + 1e-9

    def reach(self, azimuth_deg: float, elevation_deg: float, radius: float, turntable_rad: float,
              q_current: np.ndarray | None, contacts: Contacts | None = None, vary_elevation: bool = True) -> Reach:
        """Joints (and turntable) for the viewpoint (module docstring). With a turntable the viewpoint is in the
        object frame: the arm alone while the camera's workcell azimuth stays in its sector, else the turntable
        turns the object so that the camera goes to the home azimuth. Without one it is a cell view
        (``turntable_rad`` is ignored): outside the reachable views the nearest allowed one is taken. Outside the
        reachability map the nearest viewpoint on it is taken; a viewpoint the IK cannot reach (with ``contacts``:
        collision-free) is replaced by the nearest view it reaches (``vary_elevation`` False: at the same
        elevation only), else (no ``contacts``) the nearest pose it found; ``note`` says so. NoSafeView (with
        ``contacts``) when no view near it is reachable without a contact."""
        cfg = self.config
        target = (float(azimuth_deg), float(elevation_deg), float(radius))
        el = float(np.clip(elevation_deg, *cfg.reach_elevation_deg))
        r = float(np.clip(radius, *cfg.reach_radius))
        notes = []
        if (el, r) != (target[1], target[2]):
            notes.append(f"outside the reachability map (elevation {cfg.reach_elevation_deg}, radius "
                         f"{cfg.reach_radius}): elevation {el:g}, radius {r:g} instead")
        if not cfg.has_turntable:
            return self._reach_cell(target, el, r, q_current, contacts, vary_elevation, notes)
        yaw = float(np.degrees(turntable_rad))
        world = azimuth_deg + yaw
        if not self.in_sector(world):
            yaw = float(np.mod(cfg.home_azimuth_deg - azimuth_deg, 360.0))
            world = cfg.home_azimuth_deg
        yaw_rad = float(np.arctan2(np.sin(np.radians(yaw)), np.cos(np.radians(yaw))))
        eye, rot = self._look(world, el, r)
        if contacts is not None:
            return self._settle_view(target, (float(np.mod(world, 360.0)), el, r), yaw_rad, q_current, contacts,
                                     vary_elevation, notes)
        try:
            q = self.solve(eye, rot, q_current)
        except IKFailed as err:
            q = self.solve(eye, rot, q_current, best_effort=True)
            notes.append(f"{err}; the nearest pose found instead")
        reached = self.viewpoint(q, yaw_rad)
        return Reach(q, yaw_rad, target, reached, "; ".join(notes), commanded=(float(np.mod(world, 360.0)), el, r))

    def _reach_cell(self, target: tuple[float, float, float], el: float, r: float, q_current: np.ndarray | None,
                    contacts: Contacts | None, vary_elevation: bool, notes: list[str]) -> Reach:
        """``reach`` without a turntable: the target is a cell view, limited to ``self.limits``."""
        az = float(np.mod(target[0], 360.0))
        if not bool(self.limits.contains(np.array([[az, el]]))[0]):
            near = self.limits.nearest(np.array([az, el]))
            notes.append(f"outside the arm's reachable views (azimuth {[list(s) for s in self.config.reach_azimuth_deg]}"
                         f", elevation {list(self.config.reach_elevation_deg)} deg): the nearest allowed view "
                         f"({near[0]:.2f}, {near[1]:.2f}) deg instead")
            az, el = float(near[0]), float(near[1])
        return self._settle_view(target, (az, el, r), 0.0, q_current, contacts, vary_elevation, notes)

    def _limits_of(self) -> ViewLimits:
        """The workcell views the nearest-view search may use: the arm's sector with a turntable (the turntable
        stays), else the arm's reachable views; elevations within the reachability map."""
        cfg = self.config
        if cfg.has_turntable:
            return ViewLimits((cfg.arm_sector_deg,), cfg.reach_elevation_deg)
        return ViewLimits(self.limits.azimuth_deg, cfg.reach_elevation_deg)

    def _settle_view(self, target: tuple[float, float, float], view: tuple[float, float, float], yaw_rad: float,
                     q_current: np.ndarray | None, contacts: Contacts | None, vary_elevation: bool,
                     notes: list[str]) -> Reach:
        """The IK of the workcell ``view`` (with ``contacts``: collision-free), else the nearest view it reaches,
        else (no ``contacts``) the best pose found; NoSafeView with ``contacts`` when none is."""
        has = self.config.has_turntable
        eye, rot = self._look(*view)
        try:
            q = self.solve(eye, rot, q_current, contacts=contacts)
            return Reach(q, yaw_rad, target, self.viewpoint(q, yaw_rad), "; ".join(notes), has, view)
        except IKFailed as err:
            failure = err
        near = next(self.nearby_reaches(view, yaw_rad, q_current, contacts, vary_elevation, target), None)
        n = self.config.ik.fallback_views
        if near is not None:
            c = near.commanded
            assert c is not None
            notes.append(f"{failure}; the nearest view it reaches ({c[0]:.2f}, {c[1]:.2f}) deg (workcell) instead")
            return Reach(near.q, yaw_rad, target, near.reached, "; ".join(notes), has, c)
        if contacts is not None:
            raise NoSafeView(f"{failure}; nor does it reach any of the {n} nearest views "
                             f"{self.config.ik.fallback_step_deg:g} deg apart (ik.fallback_views) without a contact")
        q = self.solve(eye, rot, q_current, best_effort=True)
        notes.append(f"{failure}; none of the {n} nearest views either: the nearest pose found instead")
        return Reach(q, yaw_rad, target, self.viewpoint(q, yaw_rad), "; ".join(notes), has, view)

    def nearby_views(self, view: tuple[float, float, float], vary_elevation: bool = True) -> np.ndarray:
        """Workcell views (K, 2) near ``view`` (azimuth, elevation, radius) that the search may use
        (``_limits_of``), on a grid ``ik.fallback_step_deg`` apart around it, nearest on the sphere first, the
        view itself left out, at most ``ik.fallback_views``."""
        ik = self.config.ik
        step = ik.fallback_step_deg
        k = int(np.ceil(180.0 / step))
        az = view[0] + step * np.arange(-k, k + 1)
        lo, hi = self.config.reach_elevation_deg
        els = (np.arange(lo, hi + 1e-9, step) if vary_elevation else np.array([float(np.clip(view[1], lo, hi))]))
        if vary_elevation:
            els = np.unique(np.concatenate([els, view[1] + step * np.arange(-k, k + 1)]))
            els = els[(els >= lo - 1e-9) & (els <= hi + 1e-9)]
        grid = np.array([[float(np.mod(a, 360.0)), e] for e in els for a in az])
        grid = grid[self._limits_of().contains(grid)]
        d = sphere_angle_deg(grid[:, 0], grid[:, 1], view[0], view[1])
        keep = d > 1e-6
        grid, d = grid[keep], d[keep]
        order = np.lexsort((grid[:, 1], grid[:, 0], d))  # nearest first, ties by azimuth then elevation
        return grid[order][: ik.fallback_views]

    def nearby_reaches(self, view: tuple[float, float, float], turntable_rad: float, q_current: np.ndarray | None,
                       contacts: Contacts | None, vary_elevation: bool = True,
                       target: tuple[float, float, float] | None = None) -> Iterator[Reach]:
        """The views of ``nearby_views`` the IK reaches (with ``contacts``: collision-free), nearest first, as
        ``Reach`` (the turntable held at ``turntable_rad``; ``note`` names the replacement)."""
        has = self.config.has_turntable
        for az, el in self.nearby_views(view, vary_elevation):
            eye, rot = self._look(float(az), float(el), view[2])
            try:
                q = self.solve(eye, rot, q_current, contacts=contacts)
            except IKFailed:
                continue
            yield Reach(q, turntable_rad, target or view, self.viewpoint(q, turntable_rad),
                        f"the nearest view reached ({az:.2f}, {el:.2f}) deg (workcell) instead of "
                        f"({view[0]:.2f}, {view[1]:.2f})", has, (float(az), float(el), view[2]))

    def duration(self, q_from: np.ndarray, q_to: np.ndarray, turntable_from: float, turntable_to: float) -> float:
        """Seconds for a joint-space move at the configured velocity limits (the slowest joint decides)."""
        return move_duration(q_from, q_to, turntable_from, turntable_to, self.velocity_limits,
                             self.config.turntable_velocity_rad_s)
