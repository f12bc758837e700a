"""Fixtures of the view-set tests: ``blocks_view_set`` is the SYNTHETIC set of tools/make_view_set.py (the test
blocks rendered by the simulator on a mild background, lighting that changes with the azimuth, sensor noise; COIL
layout, 4 classes x 72 views, 32x32), written once per test session."""
from __future__ import annotations

from pathlib import Path

import pytest
from view_set_support import BLOCKS


@pytest.fixture(scope="session")
def blocks_view_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from make_view_set import make_view_set

    root = tmp_path_factory.mktemp("view_set")
    folder = root / "blocks"
    make_view_set(folder, str(BLOCKS), step=5.0, size=32, cache_dir=str(root / "cache"))
    return folder
