"""Support of the view-set tests (no tests here): drawn COIL-layout folders (numpy, no renderer), the example
scenario's path, and a block of the simulator package for the tests that must run without meshes or a renderer."""
from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

REPO = Path(__file__).resolve().parents[2]
#: the shipped example scenario of a view set
EXAMPLE = REPO / "avr_nodes" / "config" / "view_sets" / "coil.yaml"
BLOCKS = REPO / "tests" / "objects" / "data" / "blocks.yaml"


def drawn_view(class_index: int, azimuth: float, size: int = 24, colour: bool = False) -> np.ndarray:
    """A drawn stand-in photograph: a disc on a circle at the azimuth, ``class_index + 1`` dark bars."""
    y, x = np.mgrid[0:size, 0:size].astype(np.float64)
    a = np.radians(azimuth)
    cx, cy = size / 2 + size / 4 * np.cos(a), size / 2 + size / 4 * np.sin(a)
    img = 40.0 + 160.0 * (((x - cx) ** 2 + (y - cy) ** 2) < (size / 6) ** 2)
    for b in range(class_index + 1):
        img[2:5, 2 + 3 * b:4 + 3 * b] = 0.0
    out = np.clip(img, 0, 255).astype(np.uint8)
    return np.stack([out, out // 2, out], axis=-1) if colour else out


def write_coil_folder(folder: Path, n_classes: int = 4, step: float = 5.0, size: int = 24,
                      azimuths: Sequence[float] | None = None) -> Path:
    """A COIL-layout folder of drawn views (``obj<N>__<angle>.png``)."""
    folder.mkdir(parents=True, exist_ok=True)
    angles = np.arange(0.0, 360.0, step) if azimuths is None else np.asarray(azimuths, dtype=np.float64)
    for c in range(n_classes):
        for az in angles:
            Image.fromarray(drawn_view(c, float(az), size)).save(folder / f"obj{c + 1}__{az:g}.png")
    return folder


def block_the_simulator(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every import of avr_sim or pybullet fails from here on, and the object-set lookup raises."""
    import avr_nodes.assembly as assembly

    for name in [n for n in sys.modules if n.split(".")[0] in ("avr_sim", "pybullet", "pybullet_data")]:
        monkeypatch.setitem(sys.modules, name, None)
    for name in ("avr_sim", "pybullet", "pybullet_data"):
        monkeypatch.setitem(sys.modules, name, None)

    def no_object_set(name: str) -> tuple[str, ...]:
        raise AssertionError(f"the object set {name!r} was read for a view-set scenario")

    monkeypatch.setattr(assembly, "object_set_class_names", no_object_set)
