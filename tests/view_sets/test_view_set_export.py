"""tools/bag_to_view_set.py: a recorded bag's captures become a manifest view set whose views are the recorded
images at the reached poses (the sample bag of a planner run on the cups)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from bag_to_view_set import export, main

from avr_nodes.core.view_sets import ImageRule, read_view_set
from avr_nodes.teach.captures import read_all

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "cups_sample"


def test_a_bag_exports_to_a_view_set_of_its_captures(tmp_path, capsys):
    captures = read_all([SAMPLE], 2)
    assert main([str(SAMPLE), "--out", str(tmp_path / "vs")]) == 0
    assert f"wrote {len(captures)} views" in capsys.readouterr().out
    h, w = captures[0].image.shape[:2]
    vs = read_view_set(tmp_path / "vs" / "manifest.csv", ImageRule(w, h, 30.0, fixed_elevation_deg=20.0))
    assert vs.layout == "manifest" and vs.class_names == tuple(dict.fromkeys(c.class_name for c in captures))
    for i, cap in enumerate(captures):
        assert np.array_equal(vs.images[i], cap.image)  # the recorded image, unchanged at the scenario's size
        assert vs.poses[i, 0] == np.float64(f"{cap.pose[0] % 360.0:.6f}")
    # exported twice into one folder: the second export writes the same views (repeated poses are left out)
    assert export([SAMPLE, SAMPLE], tmp_path / "twice") == (len(captures), len(captures))
