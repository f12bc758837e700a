"""``build_model --from-bag BAG... --scenario S [--set KEY=VALUE ...] --out MODEL.npz``: the object model of a
scenario from recorded views (paper 2.2), with the statistics of a rendered model.

The captures of the bags (``teach``: image, reached camera pose, class) go onto the scenario's model grid, each
grid point the capture nearest to it within half a grid step (``core.model_build.views_on_grid``); then
``core.model_build.build_model`` extracts the features and estimates the Eq. 6 statistics exactly as for
rendered views. Bags that leave grid points uncovered are refused with a message listing them, and so are bags
recorded with other view or render settings than the scenario's (``view_mismatches``: the elevation, radius and
image size of the captures, and every setting the bags' metadata names). The model records
the scenario's settings; a scenario's ``model_file: MODEL.npz`` (or ``--set model_file=MODEL.npz``) makes the
planner, the nodes and ``experiment`` use it instead of rendering one, after checking those settings.
"""
from __future__ import annotations

import argparse
import logging
import shlex
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from avr_nodes.bags.layout import BagError
from avr_nodes.bags.reader import open_bag
from avr_nodes.core import progress
from avr_nodes.core.model_build import GridCoverageError, build_model, views_on_grid
from avr_nodes.core.params import CommandParser
from avr_nodes.core.scenario import Scenario, parse_set_items

from .captures import Capture, bag_parts, read_all

log = logging.getLogger(__name__)

#: The scenario's view and render settings a bag's metadata (``custom_data``) may name, compared when it does.
VIEW_KEYS = ("object_set", "dims", "image_width", "image_height", "fov_deg", "radius", "fixed_elevation_deg",
             "elevation_min_deg", "elevation_max_deg", "background")


def _differs(ours: object, theirs: str, tol: float) -> bool:
    if isinstance(ours, (int, float)) and not isinstance(ours, bool):
        try:
            return abs(float(theirs) - float(ours)) > tol
        except ValueError:
            return True
    return str(ours) != theirs


def view_mismatches(scenario: Scenario, captures: Sequence[Capture], metadata: Mapping[str, str] | None = None,
                    elevation_tol_deg: float = 5.0, radius_tol_m: float = 0.04) -> list[str]:
    """The view and render settings under which the captures were recorded and the scenario differs in, one
    ``setting: bag X, scenario Y`` each: the captures' elevations (``pose`` with the elevation: read with
    dims 2; 1-D scenarios at ``fixed_elevation_deg``, 2-D ones inside the elevation band, within
    ``elevation_tol_deg``), their camera distance (``radius``, within ``radius_tol_m``) and image size, and every
    ``VIEW_KEYS`` entry of the bags' ``metadata``."""
    out: list[str] = []
    for key in VIEW_KEYS:
        if metadata and key in metadata and _differs(getattr(scenario, key), metadata[key], 1e-6):
            out.append(f"{key}: bag {metadata[key]}, scenario {getattr(scenario, key)}")
    if not captures:
        return out
    el = np.array([c.pose[1] for c in captures if len(c.pose) > 1], dtype=np.float64)
    if el.size and scenario.dims == 1 and np.max(np.abs(el - scenario.fixed_elevation_deg)) > elevation_tol_deg:
        out.append(f"fixed_elevation_deg: bag {float(np.median(el)):.1f} (captures {float(el.min()):.1f} to "
                   f"{float(el.max()):.1f}), scenario {scenario.fixed_elevation_deg:g}")
    elif el.size and scenario.dims == 2 and (el.min() < scenario.elevation_min_deg - elevation_tol_deg
                                             or el.max() > scenario.elevation_max_deg + elevation_tol_deg):
        out.append(f"elevation band: bag {float(el.min()):.1f} to {float(el.max()):.1f}, scenario "
                   f"{scenario.elevation_min_deg:g} to {scenario.elevation_max_deg:g}")
    radii = np.array([c.radius for c in captures], dtype=np.float64)
    radii = radii[np.isfinite(radii)]
    if radii.size and np.max(np.abs(radii - scenario.radius)) > radius_tol_m:
        out.append(f"radius: bag {float(np.median(radii)):.3f} m (captures {float(radii.min()):.3f} to "
                   f"{float(radii.max()):.3f}), scenario {scenario.radius:g} m")
    sizes = sorted({(int(c.image.shape[1]), int(c.image.shape[0])) for c in captures})
    if sizes != [(scenario.image_width, scenario.image_height)]:
        shown = ", ".join(f"{w}x{h}" for w, h in sizes)
        out.append(f"image size: bag {shown}, scenario {scenario.image_width}x{scenario.image_height} "
                   "(image_width x image_height)")
    return out


def bag_metadata(bags: Sequence[Path]) -> dict[str, str]:
    """The ``VIEW_KEYS`` entries of the bags' metadata (of every part; the first part naming a key wins)."""
    out: dict[str, str] = {}
    for bag in bags:
        for part in bag_parts(bag):
            for key, value in open_bag(part).custom_data.items():
                if key in VIEW_KEYS:
                    out.setdefault(key, value)
    return out


def use_command(scenario: str, settings: Sequence[str], out: Path) -> str:
    """The ``experiment`` command that uses the model ``out``: the scenario and every ``--set`` build_model was
    given, then ``model_file``, quoted for a shell."""
    words = ["experiment", "--scenario", scenario]
    for item in [*settings, f"model_file={out}"]:
        words += ["--set", item]
    return " ".join(shlex.quote(w) for w in words)


def _parse(argv: Sequence[str]) -> argparse.Namespace:
    description = " ".join((__doc__ or "").split("\n\n")[0].split())
    p = CommandParser(prog="build_model", description=description)
    p.add_argument("--from-bag", nargs="+", required=True, metavar="BAG", type=Path,
                   help="bag directories of recorded views (teach: one per class or one for all)")
    p.add_argument("--scenario", default="cups", help="scenario name (cups, figures, clutter) or file (default cups)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario parameter")
    p.add_argument("--out", required=True, type=Path, help="the model file to write (.npz)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    p.add_argument("--cache-dir", help="cache directory (default $AVR_CACHE_DIR, else ~/.cache/avr)")
    p.add_argument("--no-progress", action="store_true")
    return p.parse_args(list(argv))


def main(argv: Sequence[str] | None = None) -> int:
    ns = _parse(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if ns.no_progress:
        progress.hide()
    from avr_nodes.assembly import Pipeline

    try:
        scenario = Scenario.load(ns.scenario).replace(**parse_set_items(ns.set))
    except (OSError, TypeError, ValueError) as err:
        print(f"build_model: {err}", file=sys.stderr)
        return 2
    if ns.out.exists() and not ns.overwrite:
        print(f"build_model: {ns.out} exists; pass --overwrite or another --out", file=sys.stderr)
        return 2
    pipe = Pipeline(scenario, cache_dir=ns.cache_dir, progress=not ns.no_progress)
    try:
        captures = read_all(ns.from_bag, 2)  # with the elevation, which the check needs also for a 1-D scenario
        mismatches = view_mismatches(scenario, captures, bag_metadata(ns.from_bag))
        if mismatches:
            print(f"build_model: the bags were recorded with other settings than scenario {ns.scenario!r}: "
                  f"{'; '.join(mismatches)}; build the model with the bags' settings (--set KEY=VALUE) or "
                  "teach again with the scenario's", file=sys.stderr)
            return 1
        names = pipe.class_names
        render = views_on_grid([(c.class_name, c.pose[:scenario.dims], c.image) for c in captures], names,
                               scenario.space,
                               scenario.model_azimuths(), scenario.model_elevations())
        source = {"source": "recorded views", "bags": sorted(b.name for b in ns.from_bag), "captures": len(captures)}
        model = build_model(render, names, scenario.space, scenario.model_azimuths(), scenario.model_elevations(),
                            settings=pipe.model_build_settings(render=source), rng=scenario.seed,
                            progress=not ns.no_progress)
        out = model.save(ns.out, overwrite=ns.overwrite)
    except (BagError, GridCoverageError, OSError, ValueError) as err:
        print(f"build_model: {err}", file=sys.stderr)
        return 1
    finally:
        pipe.close()
    elevations = scenario.model_elevations()  # None exactly for a 1-D scenario
    n_views = len(scenario.model_azimuths()) * (1 if elevations is None else len(elevations))
    print(f"model written: {out} ({len(names)} classes x {n_views} grid views from {len(captures)} captures, "
          f"checksum {model.checksum[:12]})")
    print(f"use it: {use_command(ns.scenario, ns.set, out)}  (or model_file: {out} in the scenario; the planner "
          "and the nodes take it from the scenario)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
