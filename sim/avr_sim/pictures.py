"""Make the documentation pictures (docs/images/*.png): every object set and the arm over the table.

    python -m avr_sim.pictures [OUT_DIR] [NAME ...]    (default: docs/images of the repository, every picture)

NAME limits the run to some pictures: cups, figures, objects10, arm.

ROS-free; deterministic (the same PNG bytes on every run of the same pybullet build).
"""
from __future__ import annotations

import logging
import sys
from pathlib import Path

import cv2
import numpy as np

from avr_nodes.core.scenario import BACKGROUNDS

from .simulator import Simulator
from .views import ModelViewRenderer

log = logging.getLogger(__name__)


def _label(img: np.ndarray, text: str) -> np.ndarray:
    out = img.copy()
    (w, h), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.4, 1)
    cv2.rectangle(out, (0, 0), (w + 6, h + 8), (20, 20, 20), -1)
    cv2.putText(out, text, (3, h + 3), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def _save(path: Path, rgb: np.ndarray) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    log.info("wrote %s", path)
    return path


def sheet(set_name: str, poses: list[list[float]], size: int, background: str = "uniform",
          columns: int | None = None) -> np.ndarray:
    """Rows = classes, columns = poses (or a wrapped grid of one view per class when ``columns`` is given)."""
    with ModelViewRenderer(set_name, width=size, height=size, encoding="rgb8", background=background) as r:
        tiles = [[_label(r.render(c, q), f"{c} az{q[0]:g} el{q[1]:g}") for q in poses] for c in r.class_names]
    if columns is None:
        return np.concatenate([np.concatenate(row, axis=1) for row in tiles], axis=0)
    flat = [t for row in tiles for t in row]
    rows = [flat[i: i + columns] for i in range(0, len(flat), columns)]
    return np.concatenate([np.concatenate(row, axis=1) for row in rows], axis=0)


def arm_pictures(out: Path) -> list[Path]:
    with Simulator("cups", dims=2, width=256, height=256, encoding="rgb8", arm_meshes="full") as sim:
        sim.reset(0, [100.0, 35.0])
        stage = sim.scene.stage
        overview, _ = stage.render_rgb([1.0, -1.35, 1.05], [-0.25, 0.0, 0.3], [0, 0, 1], 640, 480, 42.0)
        side, _ = stage.render_rgb([-0.35, 1.25, 0.45], [-0.3, 0.0, 0.2], [0, 0, 1], 480, 480, 40.0)
        view = sim.image()
        sim.reset(0, [250.0, 75.0])
        high, _ = stage.render_rgb([1.0, -1.35, 1.05], [-0.25, 0.0, 0.3], [0, 0, 1], 640, 480, 42.0)
        view_high = sim.image()
    small = [cv2.resize(v, (240, 240), interpolation=cv2.INTER_AREA) for v in (view, view_high)]
    inset = np.concatenate([_label(small[0], "camera: az 100, el 35"), _label(small[1], "camera: az 250, el 75")],
                           axis=0)
    return [
        _save(out / "arm_over_table.png", np.concatenate([overview, inset], axis=1)),
        _save(out / "arm_high_elevation.png", high),
        _save(out / "arm_side.png", side),
    ]


# the figures' items show from their own side only (quiver: back, lamp: front): front, oblique, side,
# oblique back, back, and the back from high up
FIGURE_POSES: list[list[float]] = [[0, 20], [60, 20], [90, 20], [130, 20], [180, 20], [180, 65]]
PICTURES = ("cups", "figures", "objects10", "arm")


def make_all(out: Path, names: tuple[str, ...] = PICTURES) -> list[Path]:
    unknown = sorted(set(names) - set(PICTURES))
    if unknown:
        raise ValueError(f"unknown picture names {unknown}; choose among {list(PICTURES)}")
    written = []
    if "cups" in names:
        written.append(_save(out / "cups_four_sides.png",
                             sheet("cups", [[0, 20], [90, 20], [180, 20], [270, 20], [45, 70]], 160)))
    if "figures" in names:
        written.append(_save(out / "figures.png", sheet("figures", FIGURE_POSES, 160)))
    if "objects10" in names:
        for bg in BACKGROUNDS:
            written.append(_save(out / f"objects10_{bg}.png", sheet("objects10", [[30, 30]], 128, bg, columns=5)))
    if "arm" in names:
        written += arm_pictures(out)
    return written


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    args = sys.argv[1:] if argv is None else argv
    out = Path(args[0]) if args else Path(__file__).resolve().parents[2] / "docs" / "images"
    names = tuple(args[1:]) or PICTURES
    for path in make_all(out, names):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
