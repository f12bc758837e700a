"""``experiment`` in operation (issue 14): misspelt ``--set`` keys refused in one line, scenario files as the
planner takes them, progress bars only on a terminal."""
from __future__ import annotations

import io
import json
import subprocess

import pytest

from avr_nodes import experiments as ex
from avr_nodes.core.scenario import Scenario

FAKE = "test_experiment_harness:FakeSource"
QUICK = ["--seed", "1", "--episodes-per-class", "2", "--workers", "0", "--no-plots", "--source", FAKE]


def test_a_misspelt_set_key_is_refused_naming_the_closest_key(tmp_path):
    with pytest.raises(SystemExit, match=r"^experiment: --set n_partcles: unknown scenario parameter \(did you mean "
                                         r"'n_particles'\?\)"):
        ex.main(["--out", str(tmp_path), "--set", "n_partcles=720", *QUICK])
    with pytest.raises(SystemExit, match=r"^experiment: --set: .*t_max = 0 is invalid"):
        ex.main(["--out", str(tmp_path), "--set", "t_max=0", *QUICK])


def test_the_installed_command_refuses_it_without_a_traceback(tmp_path):
    from support.ros import installed

    env, exe = installed("avr_nodes", "experiment")
    out = subprocess.run([str(exe), "--out", str(tmp_path), "--set", "n_partcles=720", "--no-progress"], env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode != 0
    assert out.stderr.strip().splitlines() == [
        "experiment: --set n_partcles: unknown scenario parameter (did you mean 'n_particles'?); the parameters "
        "are those of a scenario file (core.scenario)"], out.stderr


def test_a_scenario_file_is_accepted_as_the_planner_accepts_it(tmp_path):
    """A file (any name) runs with the tables and defaults of the paper's scenario of its object set."""
    path = Scenario.load("clutter").replace(t_max=3).save(tmp_path / "my_clutter.yaml")
    assert ex.main(["--scenario", str(path), "--out", str(tmp_path / "out"), "--no-progress", *QUICK]) == 0
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["scenario"] == "my_clutter"
    assert {e["policy"] for e in s["policies"].values()} == {"rl", "random"}  # clutter's default policies
    assert "rl(bg=heavy)" in s["policies"]  # and its rows: one per background
    with pytest.raises(SystemExit, match="neither one of cups, figures, clutter nor a scenario file"):
        ex.main(["--scenario", str(tmp_path / "missing.yaml"), "--out", str(tmp_path), *QUICK])


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bars_only_on_a_terminal(tmp_path, capsys, monkeypatch):
    # --no-progress hides the bars for the rest of a process: an earlier test's command may have said it
    monkeypatch.setattr("avr_nodes.core.progress._HIDDEN", False)
    assert ex.main(["--out", str(tmp_path / "a"), *QUICK]) == 0
    assert "\r" not in capsys.readouterr().err  # stderr is no terminal here: no bar, no carriage return
    terminal = _Terminal()
    monkeypatch.setattr("sys.stderr", terminal)
    assert ex.main(["--out", str(tmp_path / "b"), *QUICK]) == 0
    assert "\r" in terminal.getvalue() and "episodes" in terminal.getvalue()
    terminal = _Terminal()
    monkeypatch.setattr("sys.stderr", terminal)
    assert ex.main(["--out", str(tmp_path / "c"), "--no-progress", *QUICK]) == 0
    assert terminal.getvalue() == ""


def test_every_shipped_scenario_is_reachable_by_name_and_listed(tmp_path, capsys):
    from avr_nodes.core.scenario import config_dir, shipped_scenarios
    from avr_nodes.experiments.cli import _scenario

    names = shipped_scenarios()
    assert names[:3] == ("cups", "figures", "clutter")
    assert set(names) == {p.stem for p in config_dir().glob("*.yaml")} and "figures_cost" in names
    family, source, label = _scenario("figures_cost")
    assert (family, label) == ("figures", "figures_cost") and source.endswith("figures_cost.yaml")
    assert Scenario.load("figures_cost").name == "figures_cost"
    assert ex.main(["--list-scenarios"]) == 0
    assert capsys.readouterr().out.split() == list(names)
    assert ex.main(["--list-policies"]) == 0
    assert {"rl", "random", "info_gain", "info_gain_cost"} <= set(capsys.readouterr().out.split())
    with pytest.raises(SystemExit, match=r"^experiment: --scenario 'figures_cots' is no shipped scenario \(did you "
                                         r"mean 'figures_cost'\?\)"):
        _scenario("figures_cots")
    with pytest.raises(SystemExit, match=r"^experiment: --out DIR is required for a run"):
        ex.main(["--scenario", "cups"])
