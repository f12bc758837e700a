"""Where to put the object, and the ``reach:`` block a reachability map supports. ROS-free.

``search_placement``: the object's position on the table relative to the arm base that maximises the arm's own
reachable share of the view hemisphere (``core.reach``). Moving the object by (dx, dy) is moving the base by
(-dx, -dy) (``reach.placed``), so a placement is evaluated on a copy of the configuration, never by editing the file.
A coarse grid of bearings x distances over an annulus around the base, then Nelder-Mead (scipy) from the best,
within a budget of evaluations, each on a coarse map (``PlacementSettings.map``). The objective
(``PlacementSettings.objective``): ``fraction``, the reachable share of the hemisphere (ties, as a coarse map
saturates, broken by the share averaged over the radii tried), or ``block``, the share of the suggested ``reach:``
block (what an arm without a turntable may visit; ties broken by the reachable share).

``suggest_reach``: the largest block of views (cell-frame azimuth sectors x one elevation band, every view of it
reachable at every radius of a radius range) the map supports, as the configuration's ``reach:`` keys. Bounds are
grid samples (centres of reachable cells), so the block claims only what was checked.
"""
from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from . import progress
from .arm_config import ArmConfig
from .files import write_npz
from .kinematics import IKFailed
from .reach import (
    REACHABLE,
    Builder,
    ReachMap,
    ReachSettings,
    band_area,
    build_arm_ik_only,
    chain_length,
    compute_map,
    config_key,
    config_name,
    placed,
)

__all__ = ["PLACEMENT_FORMAT_VERSION", "PlacementResult", "PlacementSettings", "ReachBlock", "cached_search",
           "search_placement", "suggest_reach"]

#: the placement search's cache file format
PLACEMENT_FORMAT_VERSION = 1

#: what the placement search maximises (``PlacementSettings.objective``)
OBJECTIVES = ("fraction", "block")
#: the coarse map each placement is scored on
SEARCH_MAP = ReachSettings(step_deg=30.0, radii=2, restarts=1, max_iterations=100)


@dataclass(frozen=True)
class PlacementSettings:
    """The placement search: evaluations in all, the coarse grid, the annulus (object distance from the base,
    m) and the map each placement is scored on. The default annulus (``distance_m`` None): from the high end of
    ``reach.radius`` (the base stays outside the largest view sphere) to the arm's chain length (beyond it no
    view is reachable)."""

    budget: int = 48
    objective: str = "fraction"
    directions: int = 8
    distances: int = 4
    distance_m: tuple[float, float] | None = None
    map: ReachSettings = SEARCH_MAP

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise ValueError(f"placement objective must be one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        if self.directions < 1 or self.distances < 1:
            raise ValueError(f"placement directions and distances must be >= 1, got {self.directions}, "
                             f"{self.distances}")
        if self.budget < self.directions * self.distances:
            raise ValueError(f"placement budget {self.budget} is below the coarse grid's "
                             f"{self.directions} x {self.distances} = {self.directions * self.distances} evaluations")
        if self.distance_m is not None and not 0.0 < self.distance_m[0] < self.distance_m[1]:
            raise ValueError(f"placement distance_m must be [low, high] with 0 < low < high, got {self.distance_m}")


@dataclass(frozen=True, eq=False)
class PlacementResult:
    """The evaluated placements: the base in the object's workcell frame (N, 2), the objective's value of each on
    the search map and its tie-breaker (``Score``); the start's value and the best placement."""

    bases_xy: np.ndarray  # (N, 2)
    values: np.ndarray  # (N,)
    ties: np.ndarray  # (N,)
    start_value: float
    base_z: float
    distance_m: tuple[float, float]
    objective: str = "fraction"

    @property
    def best(self) -> int:
        return int(np.argmax(self.values + TIE_WEIGHT * self.ties))

    @property
    def best_base_xyz(self) -> tuple[float, float, float]:
        x, y = self.bases_xy[self.best]
        return float(x), float(y), self.base_z

    @property
    def best_value(self) -> float:
        return float(self.values[self.best])


#: the objective's value at one configuration (a placement of the object) and its tie-breaker, both in [0, 1]
Score = Callable[[ArmConfig], tuple[float, float]]
#: the weight of the tie-breaker in the ranking
TIE_WEIGHT = 0.01


def search_placement(config: ArmConfig, score: Score, settings: PlacementSettings, reach_length: float,
                     show_progress: bool = False) -> PlacementResult:
    """The search of the module docstring. ``score`` maps a placed configuration to its objective's value and
    tie-breaker; ``reach_length`` (m, e.g. ``reach.chain_length``) bounds the default annulus."""
    bx, by, bz = config.base_xyz
    r_lo, r_hi = (float(v) for v in config.reach_radius)
    lo, hi = settings.distance_m or (r_hi, float(reach_length))
    if not lo < hi:
        raise ValueError(f"the placement annulus is empty: distance from {lo:.3f} to {hi:.3f} m; set distance_m")
    memo: dict[tuple[float, float], tuple[float, float]] = {}
    bar = progress.bar(total=settings.budget, enabled=show_progress, desc="placements", unit="placement", leave=False)

    def evaluate(base_xy: np.ndarray) -> float:
        """The ranking value of a base position (evaluated once)."""
        key = (round(float(base_xy[0]), 4), round(float(base_xy[1]), 4))
        if key not in memo:
            # the object moves by (old base - new base): placed() then puts the base at base_xy
            memo[key] = score(placed(config, (bx - key[0], by - key[1], 0.0)))
            bar.update(1)
        return memo[key][0] + TIE_WEIGHT * memo[key][1]

    start, _ = score(config)
    try:
        for d in np.linspace(lo, hi, settings.distances):
            for phi in np.radians(np.arange(settings.directions) * 360.0 / settings.directions):
                evaluate(-d * np.array([np.cos(phi), np.sin(phi)]))  # the base as seen from the object
        best = np.array(max(memo, key=lambda k: memo[k][0] + TIE_WEIGHT * memo[k][1]))
        spacing = (hi - lo) / max(settings.distances - 1, 1) / 2.0

        def objective(v: np.ndarray) -> float:
            if not lo <= float(np.linalg.norm(v)) <= hi or len(memo) >= settings.budget:
                return 0.0  # outside the annulus or over budget: not evaluated
            return -evaluate(v)

        if len(memo) < settings.budget:
            simplex = np.array([best, best + [spacing, 0.0], best + [0.0, spacing]])
            minimize(objective, best, method="Nelder-Mead",
                     options={"initial_simplex": simplex, "maxfev": 4 * settings.budget, "xatol": 0.005,
                              "fatol": 1e-4})
    finally:
        bar.close()
    keys = list(memo)
    return PlacementResult(bases_xy=np.array(keys, np.float64), values=np.array([memo[k][0] for k in keys]),
                           ties=np.array([memo[k][1] for k in keys]), start_value=start, base_z=float(bz),
                           distance_m=(float(lo), float(hi)), objective=settings.objective)


# ---------------------------------------------------------------------- the reach: block
@dataclass(frozen=True)
class ReachBlock:
    """The configuration's reach keys a map supports: the elevation band and radius range, and without a
    turntable the cell-frame azimuth sectors (``()`` with one: it serves every azimuth) and the home azimuth (the
    grid azimuth nearest the middle of the widest sector). ``share``: the part of the (object-frame) hemisphere
    the block claims."""

    elevation_deg: tuple[float, float]
    radius: tuple[float, float]
    azimuth_deg: tuple[tuple[float, float], ...]
    share: float
    home_azimuth_deg: float | None = None

    def yaml(self) -> str:
        """The ``reach:`` line to put into the configuration."""
        parts = [f"elevation_deg: [{self.elevation_deg[0]:g}, {self.elevation_deg[1]:g}]",
                 f"radius: [{self.radius[0]:.3f}, {self.radius[1]:.3f}]"]
        if self.azimuth_deg:
            parts.append("azimuth_deg: [" + ", ".join(f"[{a:g}, {b:g}]" for a, b in self.azimuth_deg) + "]")
        if self.home_azimuth_deg is not None:
            parts.append(f"home_azimuth_deg: {self.home_azimuth_deg:g}")
        return "reach: {" + ", ".join(parts) + "}"


def _runs(ok: np.ndarray) -> list[tuple[int, int]]:
    """(start, length) of the runs of True in a circular boolean array; (0, n) when all are True."""
    n = len(ok)
    if ok.all():
        return [(0, n)]
    first = int(np.flatnonzero(~ok)[0])
    runs, start = [], None
    for s in range(first, first + n + 1):
        if ok[s % n] and start is None:
            start = s
        elif not ok[s % n] and start is not None:
            runs.append((start % n, s - start))
            start = None
    return runs


def _sectors(ok: np.ndarray, azimuths: np.ndarray, step: float, min_width: float) -> list[tuple[float, float]]:
    out = []
    for s, length in _runs(ok):
        if length == len(ok):
            return [(0.0, 360.0)]
        width = (length - 1) * step
        if length >= 2 and width >= min_width - 1e-9:
            out.append((float(azimuths[s]), float(azimuths[s]) + width))
    return out


def _home(sectors: list[tuple[float, float]], step: float) -> float | None:
    """The grid azimuth nearest the middle of the widest sector (None without sectors)."""
    if not sectors:
        return None
    lo, hi = max(sectors, key=lambda sec: sec[1] - sec[0])
    return float(np.mod(lo + round((hi - lo) / 2.0 / step) * step, 360.0))


def suggest_reach(m: ReachMap, min_sector_deg: float = 20.0) -> ReachBlock | None:
    """The largest block (module docstring): over every radius range of the radii tried (two at least) and every
    elevation band of two samples or more; ties go to the wider radius range. None when no block exists."""
    best: tuple[float, int, ReachBlock] | None = None
    n_r, el = len(m.radius), m.elevation_deg
    for a in range(n_r):
        for b in range(a + 1, n_r):
            ok = np.all(m.status[:, :, a:b + 1] == REACHABLE, axis=2)  # (E, A)
            for i in range(len(el)):
                for j in range(i + 1, len(el)):
                    band = np.all(ok[i:j + 1], axis=0)
                    if m.turntable_sector_deg is not None:
                        if not band[m.sector_columns(m.turntable_sector_deg)].all():
                            continue
                        sectors: list[tuple[float, float]] = []
                        share = band_area(el[i], el[j], 360.0)
                    else:
                        sectors = _sectors(band, m.azimuth_deg, m.step_deg, min_sector_deg)
                        share = sum(band_area(el[i], el[j], hi - lo) for lo, hi in sectors)
                    if share <= 0.0:
                        continue
                    block = ReachBlock((float(el[i]), float(el[j])), (float(m.radius[a]), float(m.radius[b])),
                                       tuple(sectors), float(share), _home(sectors, m.step_deg))
                    rank = (round(share, 9), b - a)
                    if best is None or rank > (best[0], best[1]):
                        best = (rank[0], rank[1], block)
    return best[2] if best is not None else None



# ---------------------------------------------------------------------- cache
def cached_search(config: ArmConfig, settings: PlacementSettings, cache_dir: Path | None, build: Builder,
                  collision: bool, show_progress: bool = False) -> tuple[PlacementResult, bool]:
    """``search_placement`` with each placement scored by ``compute_map`` on ``settings.map`` (``build``: the
    kinematics and contacts), from the cache when the same configuration and settings were searched before.
    Returns the result and whether the cache was hit."""
    code = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()  # the search's own code decides it too
    key = config_key(config, settings.map, collision, extra={"placement": dataclasses.asdict(settings), "code": code})
    path = Path(cache_dir) / "reach" / f"{config_name(config)}-placement-{key[:16]}.npz" if cache_dir else None
    if path is not None and path.is_file():
        try:
            with np.load(path, allow_pickle=False) as z:
                if int(z["format_version"]) == PLACEMENT_FORMAT_VERSION and str(z["key"]) == key:
                    lo, hi = (float(v) for v in z["distance_m"])
                    return PlacementResult(bases_xy=z["bases_xy"], values=z["values"], ties=z["ties"],
                                           start_value=float(z["start_value"]), base_z=float(z["base_z"]),
                                           distance_m=(lo, hi), objective=settings.objective), True
        except (KeyError, OSError, ValueError):
            pass  # not a placement file of this version: searched again and overwritten

    def score(cfg: ArmConfig) -> tuple[float, float]:
        try:
            kin, contacts = build(cfg, settings.map)
        except IKFailed:
            return 0.0, 0.0  # not even the views facing the base: nothing reachable there
        m = compute_map(kin, settings.map, contacts)
        if settings.objective == "fraction":
            return m.fraction, m.radius_share
        block = suggest_reach(m)
        return (block.share if block is not None else 0.0), m.fraction

    kin, _ = build_arm_ik_only(config, settings.map)
    result = search_placement(config, score, settings, chain_length(kin) or 1.0, show_progress=show_progress)
    if path is not None:
        write_npz(path, {"format_version": np.array(PLACEMENT_FORMAT_VERSION), "key": np.array(key),
                         "bases_xy": result.bases_xy, "values": result.values, "ties": result.ties,
                         "start_value": np.array(result.start_value), "base_z": np.array(result.base_z),
                         "distance_m": np.asarray(result.distance_m, np.float64)}, what="placement search")
    return result, False
