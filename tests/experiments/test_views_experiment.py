"""The scenario key view_azimuth_sectors through the experiment: a 90-degree sector gets its own experience base
(trained within the sector), and every move of every policy stays within it."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from avr_nodes import experiments as ex
from avr_nodes.assembly import Pipeline
from avr_nodes.core.scenario import Scenario
from avr_nodes.core.views import ViewLimits

CUPS = {"model_azimuth_step_deg": 10.0, "n_particles": 144, "n_train_episodes": 2, "t_max": 4, "n_noisy": 4}


@pytest.mark.sim
def test_a_sector_run_trains_its_own_base_and_moves_within_it(tmp_path: Path, monkeypatch):
    pytest.importorskip("pybullet")
    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path / "cache"))
    sets = [a for k, v in CUPS.items() for a in ("--set", f"{k}={v}")]
    out = tmp_path / "out"
    rc = ex.main(["--scenario", "cups", "--seed", "3", "--episodes-per-class", "2", "--out", str(out), "--no-progress",
                  "--no-plots", "--workers", "0", "--policies", "rl,random,info_gain", "--gammas", "0",
                  "--set", "view_azimuth_sectors=[[0,90]]", *sets])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["parameters"]["view_azimuth_sectors"] == [[0.0, 90.0]]
    lines = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()[1:]]
    assert {x["setting"].split("(")[0] for x in lines} == {"rl", "random", "info_gain"}
    for x in lines:  # from a view in a 90-degree sector no allowed move is longer than 90 degrees
        assert np.all(np.abs(np.asarray(x["moves"], dtype=float)) <= 90.0 + 1e-6), x["setting"]
    sector = Pipeline(Scenario.load("cups").replace(**CUPS, view_azimuth_sectors=[[0, 90]]), progress=False)
    every = Pipeline(Scenario.load("cups").replace(**CUPS), progress=False)
    try:
        assert sector.experience_path() != every.experience_path()
        assert sector.experience_path().is_file() and not every.experience_path().is_file()
        base = sector.experience()
        assert base.config["view_limits"] == ViewLimits(((0.0, 90.0),)).to_dict()
        assert np.all(np.abs(base.actions) <= 90.0 + 1e-9)  # training drew its moves from the sector
        assert sector.make_environment("views", 0).limits == ViewLimits(((0.0, 90.0),))
        assert every.make_environment("views", 0).limits is None
    finally:
        sector.close()
        every.close()
