"""The hostile soak (issue 32, must-show): tools/soak.py --hostile, a few episodes of a tiny
scenario with every node in a process of its own while a process of its own cycles through the
attacks; and the soak's judge."""
from __future__ import annotations

import pytest

from support.ros import offset_domain

soak = pytest.importorskip("soak")

#: the soak's own domain (outsider.domain's offsets are other tests')
DOMAIN_ID = offset_domain(92)


def test_a_refusal_of_several_lines_is_one_reason_with_its_continuation():
    err = ["planner: episode 3 failed: the graph's nodes do not run what the planner runs (scenario 'tiny'); no "
           "episode started:\n",
           "  termination is announced on 'avr/node_info' with 2 different settings, a conflict (...): ...\n",
           "fix: `planner --scenario tiny`\n",
           "decision: A1 (certainty 0.95) -- correct\n",
           "  an indented line after something else is not a continuation\n",
           "planner: episode 4 failed: view 1 (stamp 5): no message on 'avr/termination'\n"]
    reasons = soak.failure_reasons(err)
    assert len(reasons) == 2
    assert soak.RIGHT_REASONS["conflict"] in reasons[0] and reasons[0].endswith("fix: `planner --scenario tiny`")
    assert "indented" not in reasons[1] and reasons[1].startswith("view 1 (stamp 5)")


def test_the_judge_names_a_wrong_reason_a_lost_episode_and_memory_growth():
    flood = ("view 1 (stamp 5): no message on 'avr/termination' ..., and the graph's topics were "
             "flooded during this step")
    wrong = "view 1 (stamp 5): no message on 'avr/termination' ...: is the termination node running"
    samples = [100.0, 101.0, 120.0, 149.0]
    good = soak.judge({"episodes": 4, "decided": 3}, [flood], 2, samples, True)
    assert good["ok"] and good["refused_by_reason"]["flood"] == 1
    assert good["rss_mb_max_over_warmup"] == 48.0
    assert not soak.judge({"episodes": 4, "decided": 3}, [wrong], 2, samples, True)["ok"]
    assert not soak.judge({"episodes": 4, "decided": 2}, [flood], 2, samples, True)["ok"]  # not run
    grown = [*samples, 152.0]  # 51 MB over the value after the warm-up
    assert not soak.judge({"episodes": 4, "decided": 4}, [], 2, grown, True)["ok"]
    assert not soak.judge({"episodes": 4, "decided": 4}, [], 2, samples, False)["ok"]  # a node gone


@pytest.mark.slow
@pytest.mark.ros
def test_a_short_hostile_soak_decides_or_rightly_refuses_every_episode(tmp_path, monkeypatch):
    pytest.importorskip("pybullet")
    from avr_nodes.assembly import Pipeline
    from avr_nodes.core.scenario import Scenario
    from avr_nodes.nodes import components

    scenario = Scenario.load("cups").replace(
        name="tiny", image_width=16, image_height=16, model_azimuth_step_deg=30.0,
        n_components=4, likelihood="gibbs", gibbs_mu=1.0, n_noisy=0, n_particles=120, t_max=12,
        certainty_threshold=1.0, policy="random")
    pipe = Pipeline(scenario, cache_dir=tmp_path / "cache", progress=False)
    components.from_pipeline(pipe)  # the model built once here, loaded by every node
    pipe.close()
    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path / "cache"))
    path = scenario.save(tmp_path / "tiny.yaml")
    try:
        result = soak.soak("processes", 16, str(path), 0, DOMAIN_ID, 2,
                           ["--cache-dir", str(tmp_path / "cache"), "--step-timeout", "3"],
                           hostile=True, attack_period=0.5)
    except FileNotFoundError as err:  # no colcon install space
        pytest.skip(str(err))
    hostile = result["hostile"]
    # every attack of the cycle ran at least once (the closing quiet period may still be running when the 16
    # episodes end: how far the cycle gets depends on the machine's speed, not on the graph)
    assert all(hostile["attacks"].get(a, 0) >= 1 for a in soak.ATTACKS if a != "quiet"), hostile
    assert hostile["ok"], (hostile, result["planner_stderr_tail"])
    assert result["decided"] >= 1, result
