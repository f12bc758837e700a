"""Export the captures of bags (``teach``'s parts, or a planner run) to a view set: one PNG per capture and a
``manifest.csv`` (file, class, azimuth, elevation), so a scenario's ``view_set:`` can use what the graph recorded.

    .venv/bin/python tools/bag_to_view_set.py BAG... --out DIR [--dims 1|2]

A capture is an ``avr/image`` with the ``avr/camera_pose`` of its stamp and the class of the latest
``avr/sim/reset`` before it (``avr_nodes.teach.captures``); its pose is the reached one. A capture at a pose its class
already has (within 1e-6 degrees: a view set holds one view per pose) is left out and counted. The images are
written as recorded (mono8 or colour).
"""
from __future__ import annotations

import argparse
import csv
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    if str(ROOT / sub) not in sys.path:
        sys.path.insert(0, str(ROOT / sub))

from avr_nodes.teach.captures import read_all  # noqa: E402


def export(bags: Sequence[Path], out: Path, dims: int = 1) -> tuple[int, int]:
    """Write the view set; returns (views written, captures left out as repeated poses)."""
    out.mkdir(parents=True, exist_ok=True)
    seen: dict[str, list[np.ndarray]] = {}
    rows, skipped = [], 0
    for cap in read_all(bags, 2):  # with the elevation, written in either case
        pose = np.asarray(cap.pose, dtype=np.float64)
        key = pose[:dims]
        if any(abs(((p[0] - key[0] + 180.0) % 360.0) - 180.0) < 1e-6 and np.allclose(p[1:], key[1:], atol=1e-6)
               for p in seen.get(cap.class_name, [])):
            skipped += 1
            continue
        seen.setdefault(cap.class_name, []).append(key)
        folder = out / cap.class_name
        folder.mkdir(exist_ok=True)
        name = f"{cap.class_name}/{len(seen[cap.class_name]) - 1:05d}.png"
        Image.fromarray(np.asarray(cap.image, dtype=np.uint8)).save(out / name)
        rows.append((name, cap.class_name, f"{float(pose[0]) % 360.0:.6f}", f"{float(pose[1]):.6f}"))
    with (out / "manifest.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(("file", "class", "azimuth", "elevation"))
        writer.writerows(rows)
    return len(rows), skipped


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bag_to_view_set", description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("bags", nargs="+", type=Path, metavar="BAG", help="bags or teach directories (part-*)")
    p.add_argument("--out", required=True, type=Path, help="the view set folder to write (manifest.csv inside)")
    p.add_argument("--dims", type=int, choices=(1, 2), default=1,
                   help="the pose dimension that tells poses apart (1: azimuth, 2: azimuth and elevation)")
    ns = p.parse_args(argv)
    written, skipped = export(ns.bags, ns.out, ns.dims)
    print(f"wrote {written} views to {ns.out / 'manifest.csv'} ({skipped} captures at a pose already written left out)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
