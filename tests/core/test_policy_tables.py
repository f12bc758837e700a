"""The experiment tables report both mean views beside the undecided count (issue 17)."""
from __future__ import annotations

from avr_nodes.experiments.tables import markdown_tables


def _entry(policy: str, setting: dict, mean_views: float, all_views: float, undecided: int) -> dict:
    return {"policy": policy, "setting": setting, "groups": ["table1"], "episodes": 100,
            "rate_at_t": [0.5, 0.9, 1.0], "mean_views": mean_views, "mean_views_ci95": [mean_views - 0.1, mean_views + 0.1],
            "mean_views_undecided_as_t_max": all_views, "undecided": undecided}


def _summary() -> dict:
    return {"scenario": "cups", "seed": 0, "episodes_per_class": 25, "paper_episodes_per_class": 250,
            "class_names": ["A1", "A2", "B1", "B2"], "t_max": 3, "certainty_threshold": 0.9,
            "run_time_seconds": {"total": 1.0, "prepare": 0.0, "evaluate": 1.0}, "workers": 1,
            "policies": {"random": _entry("random", {}, 2.5, 2.6, 4),
                         "rl(gamma=0,D=20)": _entry("rl", {"gamma": 0.0, "kernel_width": 20.0}, 2.33, 2.97, 47)}}


def test_every_row_has_both_mean_views_beside_the_undecided_count() -> None:
    text = markdown_tables(_summary())
    assert "| μ_VP decided [95 % CI] | μ_VP undecided = T_max | undecided | n |" in text
    assert "| 2.33 [2.23, 2.43] | 2.97 | 47 | 100 |" in text
    assert "| 2.50 [2.40, 2.60] | 2.60 | 4 | 100 |" in text


def test_a_summary_without_the_all_episodes_mean_gets_a_dash() -> None:
    s = _summary()
    del s["policies"]["random"]["mean_views_undecided_as_t_max"]
    assert "| 2.50 [2.40, 2.60] | - | 4 | 100 |" in markdown_tables(s)
