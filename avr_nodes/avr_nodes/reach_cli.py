"""``reach --arm-config NAME|FILE [--object-xyz X Y Z]``: which cell views an arm reaches, where to put the object.

Prints the reachable share of the view hemisphere for the object placement (IK inside the joint limits and
collision-free in the configuration's planning scene, ``core.reach``; with a turntable also the share the
turntable gives), the ``reach:`` block the map supports, and the object placement on the table that maximises the
share (``core.reach_placement``: the ``base: {xyz: ...}`` line to put into the configuration). Writes a plot of
the hemisphere coloured by reachability (``--out``, and ``<out>-best.png`` for the best placement). The maps
and the search are cached below ``$AVR_CACHE_DIR`` (``reach/``), keyed by the configuration's content.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.artist import Artist
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle

from avr_nodes.core import progress
from avr_nodes.core.arm_config import ArmConfig, ArmConfigError, load_arm_config
from avr_nodes.core.cache import default_cache_dir
from avr_nodes.core.files import FileWriteError, check_writable_dir
from avr_nodes.core.kinematics import IKFailed
from avr_nodes.core.params import CommandParser
from avr_nodes.core.planning_scene import PlanningSceneError
from avr_nodes.core.reach import (
    IK_FAILS,
    IN_COLLISION,
    REACHABLE,
    ReachMap,
    ReachSettings,
    build_arm,
    build_arm_ik_only,
    cached_map,
    config_name,
    placed,
)
from avr_nodes.core.reach_placement import (
    OBJECTIVES,
    SEARCH_MAP,
    PlacementResult,
    PlacementSettings,
    ReachBlock,
    cached_search,
    suggest_reach,
)

PROG = "reach"
#: the placement search's objectives as printed
OBJECTIVE_NAMES = {"fraction": "reachable share", "block": "reach block's share"}
#: colours: IK fails, in collision, then reachable at 1, 2, ... radii (light to dark green)
FAIL_COLOUR, COLLISION_COLOUR, BLOCK_COLOUR = "#d9d9d9", "#e6550d", "#2b6cb0"


def _parse(argv: Sequence[str]) -> argparse.Namespace:
    p = CommandParser(prog=PROG, description=(__doc__ or "").splitlines()[0])
    p.add_argument("--arm-config", required=True, metavar="NAME|FILE",
                   help="a shipped arm name (avr_nodes/config/arms/<name>.yaml) or an arm configuration file")
    p.add_argument("--object-xyz", nargs=3, metavar=("X", "Y", "Z"), default=["0", "0", "0"],
                   help="the object on the table, m, in the configuration's workcell frame (default 0 0 0: where "
                        "the configuration puts it); the base moves by minus this")
    p.add_argument("--step-deg", type=float, default=10.0, help="grid resolution, azimuth and elevation (default 10)")
    p.add_argument("--radii", type=int, default=3, help="radii tried over reach.radius, both ends (default 3)")
    p.add_argument("--restarts", type=int, default=ReachSettings.restarts,
                   help=f"random IK starts of a view the warm start misses (default {ReachSettings.restarts})")
    p.add_argument("--no-collision", action="store_true", help="IK alone, no planning-scene collision checks")
    p.add_argument("--no-search", action="store_true", help="no placement search")
    p.add_argument("--budget", type=int, default=PlacementSettings.budget,
                   help=f"placements the search evaluates (default {PlacementSettings.budget})")
    p.add_argument("--objective", choices=OBJECTIVES, default=PlacementSettings.objective,
                   help="what the search maximises: fraction (the reachable share of the hemisphere) or block (the "
                        "share of the suggested reach block: what an arm without a turntable may visit); default "
                        f"{PlacementSettings.objective}")
    p.add_argument("--bearings", type=int, default=PlacementSettings.directions,
                   help=f"the search's coarse grid: bearings (default {PlacementSettings.directions})")
    p.add_argument("--distances", type=int, default=PlacementSettings.distances,
                   help=f"the search's coarse grid: distances (default {PlacementSettings.distances})")
    p.add_argument("--search-step-deg", type=float, default=SEARCH_MAP.step_deg,
                   help=f"grid of the map each placement is scored on (default {SEARCH_MAP.step_deg:g})")
    p.add_argument("--distance", nargs=2, type=float, metavar=("LO", "HI"), default=None,
                   help="the search's annulus: object distance from the base, m (default: reach.radius low to the "
                        "arm's chain length minus it)")
    p.add_argument("--out", type=Path, default=None, help="the plot (PNG; default out/reach/<name>.png)")
    p.add_argument("--cache-dir", type=Path, default=None, help="cache (default $AVR_CACHE_DIR, else ~/.cache/avr)")
    p.add_argument("--no-cache", action="store_true", help="compute everything again and store nothing")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (they are drawn only on a terminal)")
    return p.parse_args(list(argv))


def _object_xyz(raw: Sequence[str]) -> tuple[float, float, float]:
    try:
        x, y, z = (float(v) for v in raw)
    except ValueError:
        raise ValueError(f"--object-xyz takes three numbers X Y Z in metres, got {' '.join(raw)!r}") from None
    if not all(math.isfinite(v) and abs(v) <= 10.0 for v in (x, y, z)):
        raise ValueError(f"--object-xyz must be finite and within 10 m, got {' '.join(raw)!r}")
    return x, y, z


def _pct(v: float) -> str:
    return f"{100.0 * v:.1f} %"


def _bearing(base_xyz: tuple[float, float, float]) -> float:
    """The cell-frame azimuth of the arm base as seen from the object."""
    return float(np.mod(np.degrees(np.arctan2(base_xyz[1], base_xyz[0])), 360.0))


def describe(m: ReachMap, block: ReachBlock | None) -> list[str]:
    """The printed figures of a map."""
    radii = ", ".join(f"{r:.3f}" for r in m.radius)
    el = m.elevation_deg
    d = float(np.hypot(m.base_xyz[0], m.base_xyz[1]))
    lines = [f"map: {len(m.azimuth_deg)} azimuths x {len(el)} elevations ({m.step_deg:g} deg grid, elevations "
             f"{el[0]:g}-{el[-1]:g}), radii {radii} m (a view counts reachable at any of them), "
             + ("IK + collisions" if m.collision_checked else "IK only (no collision checks)"),
             f"base: {d:.3f} m from the object at azimuth {_bearing(m.base_xyz):.0f} deg (base xyz "
             f"[{m.base_xyz[0]:.3f}, {m.base_xyz[1]:.3f}, {m.base_xyz[2]:.3f}], yaw {m.base_yaw_deg:g} deg)",
             f"reachable: {_pct(m.fraction)} of the view hemisphere (cells weighted by solid angle); IK fails "
             f"{_pct(m.share(IK_FAILS))}, in collision {_pct(m.share(IN_COLLISION))}"]
    counts = m.contact_counts()
    if counts:
        lines.append("  most frequent contacts: " + ", ".join(f"{n} ({c} views)" for n, c in counts[:3]))
    if m.turntable_fraction is not None:
        rows = m.elevation_deg[m.turntable_rows()]
        lo, hi = m.turntable_sector_deg or (0.0, 0.0)
        at = f"at elevations {', '.join(f'{e:g}' for e in rows)}" if len(rows) else "at no elevation"
        lines.append(f"with the turntable: {_pct(m.turntable_fraction)} of the object's view hemisphere (the arm "
                     f"reaches its whole sector [{lo:g}, {hi:g}] {at})")
    if block is None:
        lines.append("suggested reach block: none (no two neighbouring grid views are reachable at two radii)")
    else:
        lines += [f"suggested reach block ({_pct(block.share)} of the hemisphere, every grid view of it reachable "
                  "at every radius of the range):", f"  {block.yaml()}"]
    return lines


# ---------------------------------------------------------------------- plot
def _colours(n_radii: int) -> list[str]:
    greens = ["#c7e9c0", "#a1d99b", "#74c476", "#41ab5d", "#238b45", "#006d2c", "#00441b"]
    pick = np.linspace(1, len(greens) - 1, n_radii).round().astype(int) if n_radii > 1 else [len(greens) - 2]
    return [FAIL_COLOUR, COLLISION_COLOUR] + [greens[i] for i in pick]


def _classes(m: ReachMap) -> np.ndarray:
    """(E, A) colour index: 0 IK fails, 1 in collision, 1 + k reachable at k radii."""
    n_ok = np.sum(m.status == REACHABLE, axis=2)
    return np.where(n_ok > 0, 1 + n_ok, np.where(m.cells == IN_COLLISION, 1, 0))


def plot_map(m: ReachMap, path: Path, block: ReachBlock | None, search: PlacementResult | None = None,
             note: str = "") -> Path:
    """The hemisphere coloured by reachability (matplotlib Agg, PNG): the azimuth-elevation map, the view from
    above, and the evaluated placements when ``search`` is given."""
    colours = _colours(len(m.radius))
    cmap = ListedColormap(colours)
    cls = _classes(m)
    half = m.step_deg / 2.0
    az_edges = np.append(m.azimuth_deg - half, m.azimuth_deg[-1] + half)
    el_edges = np.concatenate([[0.0], (m.elevation_deg[1:] + m.elevation_deg[:-1]) / 2.0, [90.0]])
    bearing = _bearing(m.base_xyz)
    panels = 3 if search is not None else 2
    fig = Figure(figsize=(5.6 * panels, 5.2))
    ax = fig.add_subplot(1, panels, 1)
    ax.pcolormesh(az_edges, el_edges, cls, cmap=cmap, vmin=-0.5, vmax=len(colours) - 0.5, edgecolors="white",
                  linewidth=0.3)
    ax.axvline(bearing if bearing >= -half else bearing + 360.0, color="black", ls="--", lw=1.2)
    ax.text(bearing + 1.0, 1.5, "arm base", rotation=90, ha="left", va="bottom", fontsize=8,
            bbox={"fc": "white", "ec": "none", "alpha": 0.7, "pad": 1})
    if m.turntable_sector_deg is not None:
        lo, hi = m.turntable_sector_deg
        for shift in (0.0, -360.0):
            ax.add_patch(Rectangle((lo + shift, 0), hi - lo, 90, fill=False, ec="black", lw=2.0, ls=":"))
    if block is not None:
        lo_e, hi_e = block.elevation_deg
        for lo, hi in block.azimuth_deg or ((-half, 360.0 - half),):
            for shift in (0.0, -360.0):
                ax.add_patch(Rectangle((lo + shift, lo_e), hi - lo, hi_e - lo_e, fill=False, ec=BLOCK_COLOUR, lw=2))
    ax.set_xlim(az_edges[0], az_edges[-1])
    ax.set_ylim(0, 90)
    ax.set_xlabel("cell-frame azimuth (deg)")
    ax.set_ylabel("elevation (deg)")
    ax.set_xticks(np.arange(0, 361, 45))
    ax.set_title("views: azimuth x elevation", fontsize=10)
    names = ["IK fails", "in collision"] + [f"reachable at {k} of {len(m.radius)} radii"
                                            for k in range(1, len(m.radius) + 1)]
    handles: list[Artist] = [Patch(color=c, label=n) for c, n in zip(colours, names)]
    handles.append(Patch(fill=False, ec=BLOCK_COLOUR, lw=2, label="suggested reach block"))
    handles.append(Line2D([], [], color="black", ls="--", marker="s", label="arm base direction"))
    if m.turntable_sector_deg is not None:
        handles.append(Patch(fill=False, ec="black", ls=":", lw=1.5, label="turntable: the arm's sector"))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=7, frameon=False)

    top = fig.add_subplot(1, panels, 2, projection="polar")  # zenith at the centre, the horizon at the rim
    top.pcolormesh(np.radians(az_edges), 90.0 - el_edges, cls, cmap=cmap, vmin=-0.5, vmax=len(colours) - 0.5,
                   edgecolors="white", linewidth=0.1)
    top.plot([np.radians(bearing)] * 2, [0.0, 90.0], color="black", ls="--", lw=1.0)
    top.plot([np.radians(bearing)], [90.0], marker="s", ms=10, color="black", clip_on=False)
    top.set_ylim(0, 90)
    top.set_yticks([0, 30, 60, 90])
    top.set_yticklabels(["90", "60", "30", "0 deg"], fontsize=7)
    top.set_title("from above (centre: zenith, rim: horizon)", fontsize=10, pad=18)

    if search is not None:
        ax3 = fig.add_subplot(1, panels, 3)
        rel = -search.bases_xy  # the object relative to the base
        sc = ax3.scatter(rel[:, 0], rel[:, 1], c=100 * search.values, cmap="viridis", s=30, vmin=0, vmax=100)
        fig.colorbar(sc, ax=ax3, label=f"{OBJECTIVE_NAMES[search.objective]} % (search map)")
        b = rel[search.best]
        ax3.plot(*b, marker="*", ms=16, mec="black", mfc="gold", label="best")
        ax3.plot(-m.base_xyz[0], -m.base_xyz[1], marker="x", ms=10, color="red", label="this map's object")
        ax3.plot(0, 0, marker="s", ms=12, color="black", label="arm base")
        for r in search.distance_m:
            t = np.linspace(0, 2 * np.pi, 200)
            ax3.plot(r * np.cos(t), r * np.sin(t), color="grey", lw=0.8, ls="--")
        ax3.set_aspect("equal")
        ax3.set_xlabel("object x - base x (m)")
        ax3.set_ylabel("object y - base y (m)")
        ax3.set_title(f"placements searched ({len(search.values)})", fontsize=10)
        ax3.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, frameon=False)
    title = f"{m.name}: {_pct(m.fraction)} of the view hemisphere reachable"
    if m.turntable_fraction is not None:
        title += f", {_pct(m.turntable_fraction)} with the turntable"
    fig.suptitle(title + (f"\n{note}" if note else ""), fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


# ---------------------------------------------------------------------- command
def _fail(message: str, code: int = 2) -> int:
    print(f"{PROG}: {message}", file=sys.stderr)
    return code


def run(ns: argparse.Namespace) -> int:
    try:
        xyz = _object_xyz(ns.object_xyz)
        settings = ReachSettings(step_deg=ns.step_deg, radii=ns.radii, restarts=ns.restarts)
        search_settings = PlacementSettings(budget=ns.budget, objective=ns.objective, directions=ns.bearings,
                                            distances=ns.distances,
                                            distance_m=tuple(ns.distance) if ns.distance else None,
                                            map=dataclasses.replace(SEARCH_MAP, step_deg=ns.search_step_deg))
        config: ArmConfig = placed(load_arm_config(ns.arm_config), xyz)
    except (ArmConfigError, PlanningSceneError, ValueError) as err:
        return _fail(str(err))
    cache = None if ns.no_cache else (ns.cache_dir or default_cache_dir())
    build = build_arm_ik_only if ns.no_collision else build_arm
    collision = not ns.no_collision
    name = config_name(config)
    out = ns.out or Path("out") / "reach" / f"{name}.png"
    try:
        check_writable_dir(out.parent, "--out")
    except FileWriteError as err:
        return _fail(str(err))
    print(f"arm configuration: {name} ({config.source}); object at [{xyz[0]:g}, {xyz[1]:g}, {xyz[2]:g}] m")
    try:
        m, hit = cached_map(config, settings, cache, build, collision, show_progress=not ns.no_progress)
        print(("from the cache: " if hit else "computed: ") + (m.key[:16] if cache else "(not cached)"))
        block = suggest_reach(m)
        for line in describe(m, block):
            print(line)
        search = None
        if not ns.no_search:
            search, hit = cached_search(config, search_settings, cache, build, collision,
                                        show_progress=not ns.no_progress)
            lo, hi = search.distance_m
            print(f"placement search{' (from the cache)' if hit else ''}: {len(search.values)} placements, "
                  f"object {lo:.3f}-{hi:.3f} m from the base ({search_settings.directions} bearings x "
                  f"{search_settings.distances} distances, then Nelder-Mead), each on a "
                  f"{search_settings.map.step_deg:g} deg map, maximising the {OBJECTIVE_NAMES[search.objective]}: "
                  f"best {_pct(search.best_value)}, this placement {_pct(search.start_value)}")
        plot = plot_map(m, out, block, search, note=f"base at {_bearing(m.base_xyz):.0f} deg, "
                        f"{np.hypot(*m.base_xyz[:2]):.3f} m from the object")
        if search is not None:
            bx, by, bz = search.best_base_xyz
            best_cfg = placed(config, (config.base_xyz[0] - bx, config.base_xyz[1] - by, 0.0))
            best, _ = cached_map(best_cfg, settings, cache, build, collision, show_progress=not ns.no_progress)
            best_block = suggest_reach(best)
            dx, dy = config.base_xyz[0] + xyz[0] - bx, config.base_xyz[1] + xyz[1] - by  # from the file's placement
            print(f"best placement: the object moved by [{dx:.3f}, {dy:.3f}] m on the table from where the file has it "
                  f"(the base {np.hypot(bx, by):.3f} m from it, at cell azimuth {_bearing((bx, by, bz)):.0f} deg); "
                  "put into the configuration:")
            print(f"  base: {{xyz: [{bx:.3f}, {by:.3f}, {bz:.3f}], yaw_deg: {config.base_yaw_deg:g}}}")
            if xyz[2]:
                print(f"  planning_scene: {{table_height: {config.planning_scene.table_height:.3f}}}   (the object "
                      f"stands {xyz[2]:g} m above the table)")
            print(f"there ({settings.step_deg:g} deg map):")
            for line in describe(best, best_block)[1:]:
                print(line)
            best_plot = plot_map(best, out.with_name(out.stem + "-best.png"), best_block,
                                 note="the best placement of the search")
            print(f"plot: {plot} (this placement), {best_plot} (the best placement)")
        else:
            print(f"plot: {plot}")
    except (IKFailed, PlanningSceneError, ValueError) as err:
        return _fail(str(err), 1)
    except OSError as err:  # a plot or cache file that cannot be written
        return _fail(f"cannot write: {err}", 1)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    ns = _parse(sys.argv[1:] if argv is None else argv)
    if ns.no_progress:
        progress.hide()
    return run(ns)


if __name__ == "__main__":
    sys.exit(main())
