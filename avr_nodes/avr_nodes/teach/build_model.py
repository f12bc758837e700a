"""``build_model --from-bag BAG... --scenario S [--set KEY=VALUE ...] --out MODEL.npz``: the object model of a
scenario from recorded views (paper 2.2), with the statistics of a rendered model.

The captures of the bags (``teach``: image, reached camera pose, class) go onto the scenario's model grid, each
grid point the capture nearest to it within half a grid step (``core.model_build.views_on_grid``); then
``core.model_build.build_model`` extracts the features and estimates the Eq. 6 statistics exactly as for
rendered views. Bags that leave grid points uncovered are refused with a message listing them. The model records
the scenario's settings; a scenario's ``model_file: MODEL.npz`` (or ``--set model_file=MODEL.npz``) makes the
planner, the nodes and ``experiment`` use it instead of rendering one, after checking those settings.
"""
from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from avr_nodes.bags.layout import BagError
from avr_nodes.core import progress
from avr_nodes.core.model_build import GridCoverageError, build_model, views_on_grid
from avr_nodes.core.scenario import Scenario, parse_set_items

from .captures import read_all

log = logging.getLogger(__name__)


def _parse(argv: Sequence[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="build_model", description=(__doc__ or "").splitlines()[0])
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
        captures = read_all(ns.from_bag, scenario.dims)
        names = pipe.class_names
        render = views_on_grid([(c.class_name, c.pose, c.image) for c in captures], names, scenario.space,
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
    n_views = len(scenario.model_azimuths()) * (1 if scenario.dims == 1 else len(scenario.model_elevations()))
    print(f"model written: {out} ({len(names)} classes x {n_views} grid views from {len(captures)} captures, "
          f"checksum {model.checksum[:12]})")
    print(f"use it: experiment --scenario {ns.scenario} --set model_file={out}  (or model_file: {out} in the "
          "scenario; the planner and the nodes take it from the scenario)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
