"""A scenario on a view set: ``experiment`` builds the model from the model views, trains the experience base and
evaluates on the test views with no mesh, no object set and no renderer (the simulator package is blocked), and
planned viewpoint selection is at least as good as random at t = 2 on the synthetic blocks."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from view_set_support import EXAMPLE
from view_set_support import block_the_simulator as _block_the_simulator

from avr_nodes.core.scenario import Scenario, parse_set_items


def test_the_simulator_block_is_real(monkeypatch):
    _block_the_simulator(monkeypatch)
    with pytest.raises(ImportError):
        from avr_sim.views import ModelViewRenderer  # noqa: F401
    from avr_nodes.assembly import Pipeline

    with pytest.raises(AssertionError, match="object set 'cups' was read"):
        Pipeline(Scenario.load("cups"), progress=False)


def test_view_set_key_resolves_relative_to_the_scenario_file_and_stays_out_of_default_params(tmp_path):
    (tmp_path / "s.yaml").write_text("/**:\n  ros__parameters:\n    view_set: photos\n")
    assert Scenario.load(tmp_path / "s.yaml").view_set == str((tmp_path / "photos").resolve())
    assert "view_set" not in Scenario.load("cups").to_params()
    assert parse_set_items(["view_set=photos"])["view_set"] == str(Path("photos").resolve())
    assert Scenario.load(EXAMPLE).replace(view_set="x").model_azimuth_step_deg == 10.0


def test_pipeline_of_a_view_set_scenario_uses_recorded_views_only(blocks_view_set, tmp_path, monkeypatch):
    from avr_nodes.assembly import Pipeline
    from avr_nodes.core.view_sets import ViewSetEnvironment

    _block_the_simulator(monkeypatch)
    s = Scenario.load(EXAMPLE).replace(view_set=str(blocks_view_set), n_noisy=4, n_train_episodes=1, t_max=2)
    pipe = Pipeline(s, cache_dir=tmp_path / "cache", progress=False)
    assert pipe.class_names == ("obj1", "obj2", "obj3", "obj4")
    model = pipe.model()
    assert model.azimuths.tolist() == list(np.arange(0.0, 360.0, 10.0))
    assert model.inputs["settings"]["render"]["source"] == "view set"
    env = pipe.make_environment("views", 5)
    assert isinstance(env, ViewSetEnvironment)
    env.reset(2, np.array([42.0]))
    assert env.true_pose.tolist() == [45.0]  # the test views lie between the model grid's poses
    # another folder of the same settings builds another model file (its digest enters the checksum)
    other = tmp_path / "other"
    other.mkdir()
    for f in sorted(blocks_view_set.glob("obj[12]__*.png")):
        (other / f.name).write_bytes(f.read_bytes())
    pipe2 = Pipeline(s.replace(view_set=str(other)), cache_dir=tmp_path / "cache", progress=False)
    assert pipe2.class_names == ("obj1", "obj2") and pipe2.model_path() != pipe.model_path()


def test_experiment_on_a_view_set_trains_and_evaluates_without_mesh_or_renderer(blocks_view_set, tmp_path,
                                                                                 monkeypatch):
    """Measured with this seed: rate at t = 2 planned (rl, gamma 0, D 3) 65.0 %, random 47.5 % (40 episodes each)."""
    from avr_nodes.experiments.cli import main

    _block_the_simulator(monkeypatch)
    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path / "cache"))
    assert main(["--scenario", str(EXAMPLE), "--set", f"view_set={blocks_view_set}", "--set", "n_train_episodes=3",
                 "--episodes-per-class", "10", "--policies", "rl,random", "--gammas", "0", "--kernel-widths", "3",
                 "--seed", "7", "--out", str(tmp_path / "out"), "--no-plots", "--no-progress", "--workers", "0"]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["class_names"] == ["obj1", "obj2", "obj3", "obj4"]
    planned, random = (summary["policies"][k]["rate_at_t"][1] for k in ("rl(gamma=0,D=3)", "random"))
    assert planned >= random and random < 1.0, (planned, random)  # a real comparison: random errs at t = 2
    assert (tmp_path / "cache" / "experience").is_dir() and not (tmp_path / "cache" / "model_views").exists()
