"""``planner --scenario`` on a view-set scenario: the whole graph runs on recorded views (nodes.view_set_camera in
place of the simulator, the simulator package blocked) to decisions, and the recorded bag replays."""
from __future__ import annotations

from pathlib import Path

import yaml
from view_set_support import EXAMPLE, block_the_simulator


def _scenario(tmp_path: Path, view_set: Path) -> Path:
    data = yaml.safe_load(EXAMPLE.read_text())
    params = data["/**"]["ros__parameters"]
    params.update(view_set=str(view_set), n_train_episodes=2, n_noisy=10, t_max=4)
    path = tmp_path / "photos.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_planner_runs_the_graph_on_a_view_set_and_the_bag_replays(blocks_view_set, tmp_path, monkeypatch, capsys):
    from avr_nodes.bags import replay
    from avr_nodes.nodes.planner import cli

    block_the_simulator(monkeypatch)
    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(cli, "install_signal_handlers", lambda: None)
    scenario = _scenario(tmp_path, blocks_view_set)
    runs = tmp_path / "runs"
    assert cli.main(["--scenario", str(scenario), "--episodes", "2", "--seed", "3", "--policy", "random",
                     "--no-plots", "--no-progress", "--runs-dir", str(runs), "--step-timeout", "30"]) == 0
    out = capsys.readouterr().out
    assert "summary: 2 episodes" in out and "failed" not in out.split("summary:")[1].split("\n")[0]
    (bag,) = list(runs.iterdir())
    assert replay.main([str(bag), "--scenario", str(scenario)]) == 0
