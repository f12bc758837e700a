"""Reachable views: which cell views an arm may visit (:class:`ViewLimits`) and which moves that leaves from the
current view (:class:`MoveSet`); :class:`CellViews` keeps one episode's cell view under the limits.

- A *cell view* is the camera's (azimuth, elevation) in the workcell frame (origin on the object's vertical axis at
  the table top, z up; azimuth about z). Without a turntable an arm reaches only some cell views. The object's
  unknown yaw makes the *relative* (object-frame) pose, the one the belief and the renderer use, differ from the
  cell view by a constant per episode: cell azimuth = relative azimuth + yaw offset, elevation equal.
- ``ViewLimits.azimuth_deg``: cell-frame azimuth intervals ``[lo, hi]`` (degrees, ``lo < hi``, ``hi - lo <= 360``;
  an interval may wrap, e.g. ``(300, 420)`` = 300..360 and 0..60); ``()`` = every azimuth. ``elevation_deg``: the
  allowed elevation band, None = the pose space's band (an allowed band is its intersection with the pose space's).
  In a 1-D pose space (a fixed elevation) the elevation band is not used.
- ``MoveSet``: the relative moves whose target cell view lies in the limits, from one cell view:
  ``azimuth_deg`` intervals inside ``[-180, 180]`` (the targets' azimuth set shifted by the view; one that crosses
  the back of the circle is two intervals), ``elevation_deg`` the d_elevation interval (2-D; None in 1-D). Azimuth
  membership is circular: the move -180 is the move 180.
- "Nearest" (``ViewLimits.nearest``, ``MoveSet.project``) is per axis: the azimuth to the nearest end of the
  nearest interval by circular distance (unchanged when inside), the elevation clipped into the band. The sets are
  products of azimuth intervals and an elevation interval, so this is the nearest point in (azimuth, elevation)
  degrees.
- Uniform (``sample``) means uniform in degrees on each axis, as the start poses are (``core.training``).

Everything is vectorised numpy; nothing here imports rclpy.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .angles import AZIMUTH, ELEVATION, wrap_azimuth, wrap_signed
from .types import PoseSpace

__all__ = ["CellViews", "MoveSet", "ViewLimits"]

#: tolerance of the membership tests, degrees
TOLERANCE_DEG = 1e-9
#: the flat (ROS parameter) forms of "every azimuth" and "the pose space's band" (``ViewLimits.flat_settings``)
FLAT_EVERY_AZIMUTH = (0.0, 360.0)
FLAT_ANY_ELEVATION = (0.0, 90.0)


def _azimuth(value: float) -> float:
    """One azimuth into [0, 360) (``angles.wrap_azimuth``, strict)."""
    return float(wrap_azimuth(np.atleast_1d(np.float64(value)), strict=True)[0])


def _pairs(raw: object, what: str, fix: str) -> tuple[tuple[float, float], ...]:
    """A sequence of ``[lo, hi]`` number pairs as a tuple of float pairs; ValueError naming ``what`` otherwise."""
    if isinstance(raw, (str, bytes)) or not isinstance(raw, (Sequence, np.ndarray)):
        raise ValueError(f"{what} must be a list of [lo, hi] pairs of degrees ({fix}), got {raw!r}")
    out = []
    for item in raw:
        if isinstance(item, (str, bytes)) or not isinstance(item, (Sequence, np.ndarray)) or len(item) != 2:
            raise ValueError(f"{what} must be a list of [lo, hi] pairs of degrees ({fix}), got the item {item!r}")
        lo, hi = (_number(v, what, fix) for v in item)
        out.append((lo, hi))
    return tuple(out)


def _number(value: object, what: str, fix: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not np.isfinite(value):
        raise ValueError(f"{what} must hold finite numbers (degrees; {fix}), got {value!r}")
    return float(value)


def _band(raw: object, what: str, lo_limit: float, hi_limit: float, strict: bool) -> tuple[float, float]:
    """An interval ``(lo, hi)`` within ``[lo_limit, hi_limit]``, ``lo < hi`` (``strict``) or ``lo <= hi``."""
    fix = f"[lo, hi] with {lo_limit:g} <= lo {'<' if strict else '<='} hi <= {hi_limit:g}"
    if isinstance(raw, (str, bytes)) or not isinstance(raw, (Sequence, np.ndarray)) or len(raw) != 2:
        raise ValueError(f"{what} must be {fix}, got {raw!r}")
    lo, hi = (_number(v, what, fix) for v in raw)
    if not (lo_limit - TOLERANCE_DEG <= lo and hi <= hi_limit + TOLERANCE_DEG and (lo < hi if strict else lo <= hi)):
        raise ValueError(f"{what} must be {fix}, got {[lo, hi]}")
    return lo, hi


def _arcs(intervals: Sequence[tuple[float, float]]) -> np.ndarray:
    """Disjoint circular arcs ``(start in [0, 360), length)`` (K, 2) covering the union of the intervals, sorted
    by start; ``[[0, 360]]`` when they cover the whole circle."""
    if not intervals:
        return np.array([[0.0, 360.0]])
    segs = []
    for lo, hi in intervals:
        start, length = _azimuth(lo), min(hi - lo, 360.0)
        if length >= 360.0 - TOLERANCE_DEG:
            return np.array([[0.0, 360.0]])
        segs += [(start, start + length)] if start + length <= 360.0 else [(start, 360.0), (0.0, start + length - 360.0)]
    segs.sort()
    merged: list[list[float]] = []
    for a, b in segs:
        if merged and a <= merged[-1][1] + TOLERANCE_DEG:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    if len(merged) > 1 and merged[0][0] <= TOLERANCE_DEG and merged[-1][1] >= 360.0 - TOLERANCE_DEG:
        first = merged.pop(0)  # the arc through 0 degrees
        merged[-1][1] = 360.0 + first[1]
    total = sum(b - a for a, b in merged)
    if total >= 360.0 - TOLERANCE_DEG:
        return np.array([[0.0, 360.0]])
    return np.array([[a, b - a] for a, b in merged])


def _in_arcs(azimuth: np.ndarray, starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Per azimuth (N,): inside one of the arcs (circular, with the tolerance)."""
    off = np.mod(np.asarray(azimuth, dtype=np.float64)[:, None] - starts[None, :], 360.0)
    return np.any((off <= lengths[None, :] + TOLERANCE_DEG) | (off >= 360.0 - TOLERANCE_DEG), axis=1)


def _nearest_on_arcs(azimuth: np.ndarray, starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Per azimuth (N,): itself when inside an arc, else the nearest arc end (circular distance; the first on ties),
    in the input's frame (the returned value differs from the input by the signed distance)."""
    a = np.asarray(azimuth, dtype=np.float64)
    ends = np.concatenate([starts, starts + lengths])  # (2K,)
    gap = wrap_signed(ends[None, :] - a[:, None])  # signed way to each end, (N, 2K)
    j = np.argmin(np.abs(gap), axis=1)
    moved = a + gap[np.arange(a.size), j]
    return np.where(_in_arcs(a, starts, lengths), a, moved)


def _spread(starts: np.ndarray, lengths: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Positions ``u`` in [0, 1] of the arcs' total length (N,) as azimuths: the arcs laid end to end."""
    total = float(lengths.sum())
    s = np.asarray(u, dtype=np.float64) * total
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, lengths.size - 1)
    return starts[k] + np.minimum(s - cum[k], lengths[k])


def _views(views: np.ndarray, what: str) -> np.ndarray:
    v = np.asarray(views, dtype=np.float64)
    v2 = v.reshape(1, -1) if v.ndim == 1 else v
    if v2.ndim != 2 or v2.shape[1] not in (1, 2) or not np.all(np.isfinite(v2)):
        raise ValueError(f"{what} must be finite (N, D) or (D,) degrees with D = 1 (azimuth) or 2 (azimuth, "
                         f"elevation), got shape {v.shape}")
    return v2


@dataclass(frozen=True)
class ViewLimits:
    """Which cell views may be visited (module docstring); ``ViewLimits()`` allows every view."""

    azimuth_deg: tuple[tuple[float, float], ...] = ()
    elevation_deg: tuple[float, float] | None = None
    _arc_table: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        fix = "lo < hi, hi - lo <= 360; e.g. [[0, 90]] or [[300, 420]]"
        az = _pairs(self.azimuth_deg, "ViewLimits.azimuth_deg", fix)
        for lo, hi in az:
            if not (lo < hi and hi - lo <= 360.0 + TOLERANCE_DEG):
                raise ValueError(f"ViewLimits.azimuth_deg interval {[lo, hi]} must have lo < hi and hi - lo <= 360 "
                                 f"degrees (a wrapping sector is e.g. [300, 420])")
        object.__setattr__(self, "azimuth_deg", az)
        if self.elevation_deg is not None:
            object.__setattr__(self, "elevation_deg",
                               _band(self.elevation_deg, "ViewLimits.elevation_deg", 0.0, 90.0, strict=True))
        object.__setattr__(self, "_arc_table", _arcs(az))

    @property
    def arcs(self) -> np.ndarray:
        """The allowed azimuths as disjoint arcs ``(start in [0, 360), length)``, (K, 2)."""
        return np.array(self._arc_table, copy=True)

    @property
    def unrestricted(self) -> bool:
        """True when the limits allow every azimuth and set no elevation band."""
        return self.elevation_deg is None and float(self.arcs[:, 1].sum()) >= 360.0

    @property
    def azimuth_span_deg(self) -> float:
        """The total width of the allowed azimuths, degrees (360: every azimuth)."""
        return float(self.arcs[:, 1].sum())

    def band(self, space: PoseSpace) -> tuple[float, float]:
        """The allowed elevation band in ``space``: the limits' band within the pose space's (ValueError when they
        do not overlap)."""
        lo, hi = space.elevation_range
        if self.elevation_deg is None:
            return float(lo), float(hi)
        a, b = max(lo, self.elevation_deg[0]), min(hi, self.elevation_deg[1])
        if a > b:
            raise ValueError(f"view elevation band {list(self.elevation_deg)} does not overlap the pose space's band "
                             f"[{lo}, {hi}] degrees: choose a band inside it")
        return float(a), float(b)

    def contains(self, views: np.ndarray) -> np.ndarray:
        """Per cell view (N, D) (or one (D,)): whether it is allowed, (N,) bool (tolerance 1e-9 degrees)."""
        v = _views(views, "views")
        arcs = self.arcs
        ok = _in_arcs(v[:, AZIMUTH], arcs[:, 0], arcs[:, 1])
        if v.shape[1] == 2 and self.elevation_deg is not None:
            lo, hi = self.elevation_deg
            ok &= (v[:, ELEVATION] >= lo - TOLERANCE_DEG) & (v[:, ELEVATION] <= hi + TOLERANCE_DEG)
        return ok

    def nearest(self, view: np.ndarray) -> np.ndarray:
        """The nearest allowed cell view of each view (module docstring), azimuth in [0, 360); the shape of the
        input ((D,) or (N, D))."""
        v = _views(view, "view")
        arcs = self.arcs
        out = v.copy()
        out[:, AZIMUTH] = wrap_azimuth(_nearest_on_arcs(v[:, AZIMUTH], arcs[:, 0], arcs[:, 1]), strict=True)
        if v.shape[1] == 2 and self.elevation_deg is not None:
            out[:, ELEVATION] = np.clip(v[:, ELEVATION], *self.elevation_deg)
        return out.reshape(np.shape(view))

    def azimuths_at(self, u: np.ndarray) -> np.ndarray:
        """Positions ``u`` in [0, 1] along the allowed azimuths (the arcs end to end) as azimuths in [0, 360):
        a uniform ``u`` gives uniform allowed azimuths."""
        arcs = self.arcs
        return wrap_azimuth(_spread(arcs[:, 0], arcs[:, 1], u), strict=True)

    def sample(self, rng: np.random.Generator, n: int, space: PoseSpace) -> np.ndarray:
        """``n`` allowed cell views of ``space``, uniform (module docstring), (n, D); one ``rng.random((n, D))``."""
        r = rng.random((int(n), space.dims))
        out = np.empty_like(r)
        out[:, AZIMUTH] = self.azimuths_at(r[:, AZIMUTH])
        if space.dims == 2:
            lo, hi = self.band(space)
            out[:, ELEVATION] = lo + (hi - lo) * r[:, ELEVATION]
        return out

    def moves_from(self, view: np.ndarray, space: PoseSpace) -> MoveSet:
        """The moves whose target cell view is allowed, from the cell view ``view`` (D,) of ``space``."""
        v = _views(view, "view")
        if v.shape != (1, space.dims):
            raise ValueError(f"view must have {space.dims} component(s) {space.axis_names}, got shape {np.shape(view)}")
        pieces: list[tuple[float, float]] = []
        for start, length in self.arcs:
            if length >= 360.0:
                pieces = [(-180.0, 180.0)]
                break
            d0 = float(wrap_signed(start - v[0, AZIMUTH], lower_closed=True))  # in [-180, 180)
            d1 = d0 + float(length)
            if d1 <= 180.0:
                pieces.append((d0, d1))
            else:
                pieces += [(d0, 180.0), (-180.0, d1 - 360.0)]
        pieces.sort()
        elevation = None
        if space.dims == 2:
            lo, hi = self.band(space)
            e = float(v[0, ELEVATION])
            elevation = (lo - e, hi - e)
        return MoveSet(tuple(pieces), elevation)

    def to_dict(self) -> dict[str, Any]:
        """The limits as JSON-able data (``{"azimuth_deg": [[lo, hi], ...], "elevation_deg": [lo, hi] | None}``)."""
        return {"azimuth_deg": [list(p) for p in self.azimuth_deg],
                "elevation_deg": None if self.elevation_deg is None else list(self.elevation_deg)}

    def flat_settings(self) -> dict[str, list[float]]:
        """The limits as two flat number lists (ROS 2 parameters have no nested lists; the simulator node's
        parameters): ``view_azimuth_sectors`` = ``[lo1, hi1, lo2, hi2, ...]`` (``FLAT_EVERY_AZIMUTH``: every
        azimuth), ``view_elevation_band`` = ``[lo, hi]`` (``FLAT_ANY_ELEVATION``: the pose space's band)."""
        az = [v for pair in self.azimuth_deg for v in pair] or list(FLAT_EVERY_AZIMUTH)
        band = list(FLAT_ANY_ELEVATION if self.elevation_deg is None else self.elevation_deg)
        return {"view_azimuth_sectors": az, "view_elevation_band": band}

    @classmethod
    def from_flat(cls, azimuth_sectors: Sequence[float], elevation_band: Sequence[float]) -> ViewLimits:
        """The limits of :meth:`flat_settings`' two lists; ValueError naming the parameter."""
        flat = [float(v) for v in azimuth_sectors]
        if len(flat) % 2:
            raise ValueError(f"view_azimuth_sectors must hold [lo, hi] pairs flattened (an even count of degrees, "
                             f"e.g. [0.0, 90.0]), got {flat}")
        pairs = [] if tuple(flat) == FLAT_EVERY_AZIMUTH else [flat[i:i + 2] for i in range(0, len(flat), 2)]
        band = [] if tuple(float(v) for v in elevation_band) == FLAT_ANY_ELEVATION else list(elevation_band)
        return cls.from_settings(pairs, band)

    @classmethod
    def from_settings(cls, azimuth_sectors: object, elevation_band: object) -> ViewLimits:
        """The limits of the scenario keys ``view_azimuth_sectors`` (``[]`` or ``[[lo, hi], ...]``) and
        ``view_elevation_band`` (``[]`` or ``[lo, hi]``); ValueError naming the key."""
        az = _pairs(azimuth_sectors if azimuth_sectors is not None else (), "view_azimuth_sectors",
                    "[] for every azimuth, or e.g. [[0, 90]] or [[300, 420]] (lo < hi, hi - lo <= 360)")
        try:
            az = cls(az).azimuth_deg
        except ValueError as exc:
            raise ValueError(f"view_azimuth_sectors: {exc}") from None
        raw = elevation_band if elevation_band is not None else ()
        empty = isinstance(raw, (Sequence, np.ndarray)) and not isinstance(raw, (str, bytes)) and len(raw) == 0
        band = None if empty else _band(raw, "view_elevation_band ([] for the pose space's band)", 0.0, 90.0,
                                        strict=True)
        return cls(az, band)


@dataclass(frozen=True)
class MoveSet:
    """The allowed relative moves from the current view (module docstring); ``dims`` 2 when ``elevation_deg`` is
    set."""

    azimuth_deg: tuple[tuple[float, float], ...]
    elevation_deg: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        fix = "intervals inside [-180, 180] with lo <= hi"
        az = _pairs(self.azimuth_deg, "MoveSet.azimuth_deg", fix)
        if not az:
            raise ValueError("MoveSet.azimuth_deg must hold at least one [lo, hi] interval (no move at all is no set)")
        for lo, hi in az:
            if not (-180.0 - TOLERANCE_DEG <= lo <= hi <= 180.0 + TOLERANCE_DEG):
                raise ValueError(f"MoveSet.azimuth_deg interval {[lo, hi]} must lie inside [-180, 180] with lo <= hi")
        object.__setattr__(self, "azimuth_deg", tuple(sorted(az)))
        if self.elevation_deg is not None:
            object.__setattr__(self, "elevation_deg",
                               _band(self.elevation_deg, "MoveSet.elevation_deg", -90.0, 90.0, strict=False))

    @property
    def dims(self) -> int:
        return 1 if self.elevation_deg is None else 2

    def _table(self) -> tuple[np.ndarray, np.ndarray]:
        """The azimuth intervals as circular arcs (starts, lengths): two that meet at the back of the circle
        (``[-180, a]`` and ``[b, 180]``) are one arc from ``b`` on."""
        t = np.asarray(self.azimuth_deg, dtype=np.float64)
        starts, lengths = t[:, 0], t[:, 1] - t[:, 0]
        if t.shape[0] > 1 and t[0, 0] <= -180.0 + TOLERANCE_DEG and t[-1, 1] >= 180.0 - TOLERANCE_DEG:
            starts = np.concatenate([starts[1:-1], [t[-1, 0]]])
            lengths = np.concatenate([lengths[1:-1], [lengths[-1] + lengths[0]]])
        return starts, lengths

    @property
    def azimuth_span_deg(self) -> float:
        """The total width of the allowed azimuth moves, degrees."""
        return float(self._table()[1].sum())

    def _moves(self, moves: np.ndarray) -> np.ndarray:
        m = np.asarray(moves, dtype=np.float64)
        m2 = m.reshape(1, -1) if m.ndim == 1 else m
        if m2.ndim != 2 or m2.shape[1] != self.dims or not np.all(np.isfinite(m2)):
            raise ValueError(f"moves must be finite (C, {self.dims}) or ({self.dims},) degrees for a {self.dims}-D move "
                             f"set, got shape {m.shape}")
        return m2

    def contains(self, moves: np.ndarray) -> np.ndarray:
        """Per move (C, D) (or one (D,)): whether it is allowed, (C,) bool (azimuth circular, tolerance 1e-9)."""
        m = self._moves(moves)
        starts, lengths = self._table()
        ok = _in_arcs(m[:, AZIMUTH], starts, lengths)
        if self.elevation_deg is not None:
            lo, hi = self.elevation_deg
            ok &= (m[:, ELEVATION] >= lo - TOLERANCE_DEG) & (m[:, ELEVATION] <= hi + TOLERANCE_DEG)
        return ok

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` moves uniform over the set, (n, D), azimuth in (-180, 180]; one ``rng.random((n, D))``."""
        r = rng.random((int(n), self.dims))
        return self.at(r)

    def at(self, u: np.ndarray) -> np.ndarray:
        """Moves at positions ``u`` (n, D) in [0, 1]: the azimuth along the set's arcs laid end to end (an arc
        through the back of the circle is one), in (-180, 180] (an empty total width: the intervals' points), the
        elevation along its interval."""
        u = np.asarray(u, dtype=np.float64).reshape(-1, self.dims)
        starts, lengths = self._table()
        out = np.empty_like(u)
        if float(lengths.sum()) > 0:
            out[:, AZIMUTH] = wrap_signed(_spread(starts, lengths, u[:, AZIMUTH]))
        else:
            out[:, AZIMUTH] = starts[np.minimum((u[:, AZIMUTH] * starts.size).astype(int), starts.size - 1)]
        if self.elevation_deg is not None:
            lo, hi = self.elevation_deg
            out[:, ELEVATION] = lo + (hi - lo) * u[:, ELEVATION]
        return out

    def azimuth_grid(self, n: int) -> np.ndarray:
        """``n`` azimuth moves spread evenly over the set, both ends included (n, ); one move: the middle."""
        n = int(n)
        if n < 1:
            raise ValueError(f"azimuth_grid needs n >= 1, got {n}")
        u = np.array([0.5]) if n == 1 else np.linspace(0.0, 1.0, n)
        return self.at(np.column_stack([u] + ([np.zeros(n)] if self.dims == 2 else [])))[:, AZIMUTH]

    @property
    def full_azimuth(self) -> bool:
        """True when every azimuth move is allowed."""
        return self.azimuth_span_deg >= 360.0 - 1e-6

    def project(self, moves: np.ndarray) -> np.ndarray:
        """The nearest allowed move of each move (module docstring), azimuth in [-180, 180]; the input's shape."""
        m = self._moves(moves)
        starts, lengths = self._table()
        out = m.copy()
        az = _nearest_on_arcs(m[:, AZIMUTH], starts, lengths)
        out[:, AZIMUTH] = np.where(np.abs(az) > 180.0, wrap_signed(az), az)
        if self.elevation_deg is not None:
            out[:, ELEVATION] = np.clip(m[:, ELEVATION], *self.elevation_deg)
        return out.reshape(np.shape(moves))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The set's bounding box: lower and upper move (D,) (azimuth: the lowest and highest interval ends)."""
        t = np.asarray(self.azimuth_deg, dtype=np.float64)
        lo, hi = [float(t[:, 0].min())], [float(t[:, 1].max())]
        if self.elevation_deg is not None:
            lo.append(self.elevation_deg[0])
            hi.append(self.elevation_deg[1])
        return np.array(lo), np.array(hi)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able: ``{"azimuth_deg": [[lo, hi], ...], "elevation_deg": [lo, hi] | None}``."""
        return {"azimuth_deg": [list(p) for p in self.azimuth_deg],
                "elevation_deg": None if self.elevation_deg is None else list(self.elevation_deg)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> MoveSet:
        """The set of :meth:`to_dict`'s data; ValueError naming the field when it is not one."""
        if not isinstance(d, Mapping) or "azimuth_deg" not in d:
            raise ValueError(f"a move set needs 'azimuth_deg' ([[lo, hi], ...] degrees), got {d!r}")
        return cls(d["azimuth_deg"], d.get("elevation_deg"))


class CellViews:
    """One episode's cell views under ``limits`` (module docstring): the yaw offset, the commanded cell view and
    the rule for targets outside the limits, shared by ``core.episode.RenderEnvironment`` and the simulator.

    - ``start(relative, rng)``: draws the start cell view's azimuth uniformly from the allowed azimuths (one
      ``rng.random()``); the yaw offset is that minus the relative start azimuth. The elevation stays the relative
      one, moved to the nearest allowed elevation when it lies outside the band. Returns the relative start pose.
    - ``command(move)``: the commanded target ``wrap(commanded + move)``; a target outside the limits (a caller that
      ignores the set) is replaced by the nearest allowed view, and the move executed is the one to it. Returns the
      move to execute (the given one when its target is allowed).
    - ``settle(relative)``: the view reached after the executed move and its motion noise: one outside the limits
      (through the noise) is moved to the nearest allowed view. Returns the relative pose.
    - ``allowed_moves()``: the :class:`MoveSet` from the commanded cell view.
    """

    def __init__(self, limits: ViewLimits, space: PoseSpace) -> None:
        self.limits = limits
        self.space = space
        if space.dims == 2:
            limits.band(space)  # the bands overlap, or ValueError now
        self.yaw_offset = 0.0
        self.commanded: np.ndarray | None = None

    def cell_view(self, relative: np.ndarray) -> np.ndarray:
        """The cell view of a relative pose (D,)."""
        out = np.array(relative, dtype=np.float64, copy=True).reshape(-1)
        out[AZIMUTH] = _azimuth(out[AZIMUTH] + self.yaw_offset)
        return out

    def relative_pose(self, cell: np.ndarray) -> np.ndarray:
        """The relative pose of a cell view (D,)."""
        out = np.array(cell, dtype=np.float64, copy=True).reshape(-1)
        out[AZIMUTH] = _azimuth(out[AZIMUTH] - self.yaw_offset)
        return out

    def _allowed(self, cell: np.ndarray) -> np.ndarray:
        if bool(self.limits.contains(cell)[0]):
            return cell
        near = self.limits.nearest(cell)
        if self.space.dims == 2:
            near[ELEVATION] = np.clip(near[ELEVATION], *self.limits.band(self.space))
        return near

    def start(self, relative: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        rel = np.array(relative, dtype=np.float64, copy=True).reshape(-1)
        cell_az = float(self.limits.azimuths_at(np.array([rng.random()]))[0])
        self.yaw_offset = _azimuth(cell_az - rel[AZIMUTH])
        cell = self.cell_view(rel)
        cell[AZIMUTH] = cell_az
        if self.space.dims == 2:
            cell[ELEVATION] = np.clip(cell[ELEVATION], *self.limits.band(self.space))
        self.commanded = cell
        return self.relative_pose(cell)

    def command(self, move: np.ndarray) -> np.ndarray:
        if self.commanded is None:
            raise RuntimeError("CellViews.command called before start")
        m = np.asarray(move, dtype=np.float64).reshape(-1)
        target = self.space.wrap(self.commanded + m)
        allowed = self._allowed(target)
        executed = m if allowed is target else self.space.difference(allowed, self.commanded)
        self.commanded = allowed
        return executed

    def settle(self, relative: np.ndarray) -> np.ndarray:
        cell = self.cell_view(relative)
        allowed = self._allowed(cell)
        return np.asarray(relative, dtype=np.float64).reshape(-1).copy() if allowed is cell else self.relative_pose(allowed)

    def allowed_moves(self) -> MoveSet:
        if self.commanded is None:
            raise RuntimeError("CellViews.allowed_moves called before start")
        return self.limits.moves_from(self.commanded, self.space)
