"""``experiment`` end to end on the real cups scenario pipeline, shrunk by ``--set`` overrides.

The cups model is rendered with pybullet on a coarse grid (10 degrees) into a temporary cache; training
is one episode per class; evaluation runs two episodes per class and policy on two spawned workers.
"""
from __future__ import annotations

import json

import pytest

from avr_nodes import experiments as ex

pytest.importorskip("pybullet")
pytestmark = pytest.mark.sim

SHRINK = {"model_azimuth_step_deg": 10.0, "n_particles": 144, "n_train_episodes": 1, "t_max": 3, "n_noisy": 4}


def test_cli_on_the_cups_pipeline_writes_the_summary(tmp_path, monkeypatch):
    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path / "cache"))  # inherited by the spawned workers
    out = tmp_path / "out"
    sets = [a for k, v in SHRINK.items() for a in ("--set", f"{k}={v}")]
    rc = ex.main(["--scenario", "cups", "--seed", "3", "--episodes-per-class", "2", "--out", str(out),
                  "--workers", "2", "--no-progress", "--no-plots", *sets])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["scenario"] == "cups" and s["t_max"] == 3 and s["class_names"] == ["A1", "A2", "B1", "B2"]
    assert s["config"]["parameters"]["n_particles"] == 144 and s["config"]["overrides"]["t_max"] == 3
    assert set(s["policies"]) == {"rl", "random", "info_gain"}
    for e in s["policies"].values():
        assert e["episodes"] == 8 and len(e["rate_at_t"]) == 3
        assert e["undecided"] + sum(e["views_histogram"]) == 8
    # the experience base was trained once in the main process and cached for the workers
    assert list((tmp_path / "cache" / "experience").glob("cups_*.npz"))


def test_settings_map_to_scenario_parameters(tmp_path, monkeypatch):
    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path / "cache"))
    src = ex.PipelineEpisodeSource("cups", overrides=SHRINK)
    sc = src.scenario_for(ex.Setting("rl", gamma=0.5, kernel_width=20.0, n_train=2))
    assert (sc.gamma, sc.kernel_width_d, sc.n_train_episodes, sc.n_particles) == (0.5, 20.0, 2, 144)
    # baselines ignore rl parameters; settings that differ only in D share one pipeline (one experience base)
    with src.pipeline(ex.Setting("rl", gamma=0.0, kernel_width=2.0)) as a:
        path_a, renderer_a, model_a = a.experience_path(), a.renderer(), a.model()
    with src.pipeline(ex.Setting("rl", gamma=0.0, kernel_width=50.0)) as b:
        assert b.experience_path() == path_a
        # the pool shares the renderer and the model between the settings' pipelines
        assert b.renderer() is renderer_a and b.model() is model_a
    with pytest.raises(ValueError, match="--set"):
        ex.PipelineEpisodeSource("cups", overrides={"no_such_parameter": 1})


def test_config_records_the_calibrated_gibbs_mu_only_when_calibrated(tmp_path, monkeypatch):
    """``gibbs_mu: 0`` calibrates mu on training views: the summary must say which mu the run used."""
    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path / "cache"))
    src = ex.PipelineEpisodeSource("cups", overrides={**SHRINK, "likelihood": "gibbs", "gibbs_mu": 0})
    cfg = src.config()
    with src.pipeline(ex.Setting("random")) as pipe:
        assert cfg["gibbs_mu_calibrated"] == pipe.gibbs_mu() > 0
    fixed = ex.PipelineEpisodeSource("cups", overrides={**SHRINK, "likelihood": "gibbs", "gibbs_mu": 0.5})
    assert "gibbs_mu_calibrated" not in fixed.config()
    assert "gibbs_mu_calibrated" not in ex.PipelineEpisodeSource("cups", overrides=SHRINK).config()


def test_a_row_with_an_eigenspace_of_its_own_calibrates_its_own_gibbs_mu(tmp_path, monkeypatch):
    """figures' mu (0.0264) belongs to its N_c = 20: an N_c = 5 row (--full) calibrates its own, unless --set fixes
    one; the row's summary entry says which mu it used."""
    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path / "cache"))
    figures = ex.PipelineEpisodeSource("figures")
    assert figures.scenario.gibbs_mu > 0
    assert figures.scenario_for(ex.Setting("rl", n_components=5, between_class=3)).gibbs_mu == 0.0
    assert figures.scenario_for(ex.Setting("random", n_components=5)).gibbs_mu == 0.0
    assert figures.scenario_for(ex.Setting("rl", gamma=0.5)).gibbs_mu == figures.scenario.gibbs_mu
    assert figures.scenario_for(ex.Setting("rl", n_components=20)).gibbs_mu == figures.scenario.gibbs_mu  # its own
    fixed = ex.PipelineEpisodeSource("figures", overrides={"gibbs_mu": 0.05})
    assert fixed.scenario_for(ex.Setting("rl", n_components=5)).gibbs_mu == 0.05
    # the calibrated mu of such a row (cups made Gibbs, shrunk: cheap to build)
    src = ex.PipelineEpisodeSource("cups", overrides={**SHRINK, "likelihood": "gibbs", "gibbs_mu": 0.5})
    assert src.setting_config(ex.Setting("random", n_components=5)) == {}  # --set gibbs_mu: kept, nothing resolved
    auto = ex.PipelineEpisodeSource("cups", overrides={**SHRINK, "likelihood": "gibbs", "gibbs_mu": 0})
    own = auto.setting_config(ex.Setting("random", n_components=4))
    with auto.pipeline(ex.Setting("random", n_components=4)) as pipe:
        assert own == {"gibbs_mu_calibrated": pipe.gibbs_mu()} and own["gibbs_mu_calibrated"] > 0
    assert auto.setting_config(ex.Setting("random")) == {}  # the scenario's own eigenspace: config() says it
