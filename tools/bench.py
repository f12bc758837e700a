#!/usr/bin/env python3
"""Run every benchmark script bench/bench_*.py and write bench.json at the repository root.

Each script exposes ``run() -> dict[str, float]``. The result is one flat JSON object of named
figures plus ``cpu_count``, ``date`` and ``python``; it is also printed as a table. Benchmarks are
measurements, never tests: nothing here asserts a goal.
"""
from __future__ import annotations

import argparse
import datetime as dt
import importlib.util
import json
import os
import platform
import sys
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
for sub in ("avr_interfaces", "avr_nodes", "sim", "tools"):
    sys.path.insert(0, str(ROOT / sub))
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", help="run only these scripts (stems, e.g. bench_core)")
    parser.add_argument("--out", type=Path, default=ROOT / "bench.json")
    ns = parser.parse_args(argv)
    scripts = sorted((ROOT / "bench").glob("bench_*.py"))
    if ns.only:
        scripts = [s for s in scripts if s.stem in ns.only]
    figures: dict[str, object] = {
        "cpu_count": os.cpu_count(),
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "python": platform.python_version(),
    }
    failed = []
    for script in scripts:
        start = time.perf_counter()
        print(f"== {script.name}", flush=True)
        try:
            result = _load(script).run()
        except Exception:  # a broken benchmark is reported, the others still run
            traceback.print_exc()
            failed.append(script.name)
            continue
        for key, value in result.items():
            if key in figures:
                raise SystemExit(f"bench: figure '{key}' is reported by two scripts")
            figures[key] = float(value) if isinstance(value, int | float) else value
        print(f"   ({time.perf_counter() - start:.1f} s)", flush=True)
    ns.out.write_text(json.dumps(figures, indent=2, sort_keys=True) + "\n")
    width = max(len(k) for k in figures)
    print(f"\n{'figure':<{width}}  value")
    for key in sorted(figures):
        value = figures[key]
        shown = f"{value:.3f}" if isinstance(value, float) else str(value)
        print(f"{key:<{width}}  {shown}")
    print(f"\nwrote {ns.out}")
    if failed:
        print(f"bench: these scripts failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
