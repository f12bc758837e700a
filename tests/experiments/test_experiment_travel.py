"""summary.json's mean_travel_rad / mean_duration_s (issue 18): the travel of the moves until the decision, only
when the episodes report travel (a scenario with an arm); other summaries keep their keys."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.experiments.records import EpisodeRecord
from avr_nodes.experiments.statistics import summarize


def _probs(*rows):
    return np.array(rows, dtype=np.float64)


def test_travel_until_the_decision_is_averaged_over_episodes():
    decided_at_2 = EpisodeRecord(0, 0, _probs([0.5, 0.5], [0.95, 0.05], [0.99, 0.01]),
                                 travel_rad=[1.0, 5.0], duration_s=[0.5, 2.0])
    undecided = EpisodeRecord(1, 1, _probs([0.5, 0.5], [0.5, 0.5], [0.4, 0.6]), travel_rad=[0.25, 0.75],
                              duration_s=[0.1, 0.2])
    out = summarize([decided_at_2, undecided], 0.9, 2)
    assert out["mean_travel_rad"] == pytest.approx((1.0 + (0.25 + 0.75)) / 2)  # decided: 1 move; undecided: all
    assert out["mean_duration_s"] == pytest.approx((0.5 + 0.3) / 2)


def test_no_travel_keys_without_travel():
    plain = EpisodeRecord(0, 0, _probs([0.5, 0.5], [0.95, 0.05]))
    out = summarize([plain], 0.9, 2)
    assert "mean_travel_rad" not in out and "mean_duration_s" not in out
    mixed = [plain, EpisodeRecord(0, 1, _probs([0.5, 0.5], [0.95, 0.05]), travel_rad=[1.0], duration_s=[1.0])]
    assert "mean_travel_rad" not in summarize(mixed, 0.9, 2)


def test_record_from_result_keeps_the_moves_travel():
    from avr_nodes.core.episode import EpisodeResult, StepRecord
    from avr_nodes.experiments.sources import record_from_result

    def step(t, travel):
        return StepRecord(t=t, action=None if t == 1 else np.array([10.0]), true_pose=np.array([0.0]),
                          class_probabilities=np.array([0.6, 0.4]), top_class=0, certainty=0.6,
                          pose_estimate=np.array([0.0]), travel_rad=travel, duration_s=None if travel is None else 2 * travel)

    res = EpisodeResult(0, np.array([0.0]), [step(1, None), step(2, 0.5), step(3, 1.5)], "t_max")
    rec = record_from_result(res, 0, 3)
    np.testing.assert_allclose(rec.travel_rad, [0.5, 1.5])
    np.testing.assert_allclose(rec.duration_s, [1.0, 3.0])
    plain = EpisodeResult(0, np.array([0.0]), [step(1, None), step(2, None)], "t_max")
    assert record_from_result(plain, 0, 2).travel_rad is None


def _entry(policy, rates, travel):
    return {"policy": policy, "setting": {}, "rate_at_t": rates, "mean_travel_rad": travel, "episodes": 8,
            "undecided": 0, "mean_views": 2.0, "mean_views_ci95": [1.9, 2.1], "mean_views_undecided_as_t_max": 2.0}


def _summary(lam, rl, greedy, blind):
    return {"scenario": "figures_cost", "t_max": 3, "config": {"parameters": {"travel_cost_per_rad": lam}},
            "policies": {"rl": _entry("rl", [0.4, rl[0], rl[1]], rl[2]),
                         "info_gain_cost": _entry("info_gain_cost", [0.4, greedy[0], greedy[1]], greedy[2]),
                         "info_gain": _entry("info_gain", [0.4, blind[0], blind[1]], blind[2])}}


def test_every_baseline_row_is_labelled_by_its_policy():
    from avr_nodes.experiments.tables import BASELINE_LABELS, row_label

    assert row_label(_entry("info_gain_cost", [1.0], 1.0)) == BASELINE_LABELS["info_gain_cost"]
    assert "planned" not in row_label(_entry("info_gain_cost", [1.0], 1.0))
    assert row_label(_entry("rl", [1.0], 1.0)) == "planned (rl) (scenario defaults)"
    assert row_label(_entry("some_new_policy", [1.0], 1.0)) == "some_new_policy"


def test_the_rate_against_travel_of_a_lambda_sweep(tmp_path):
    from avr_nodes.experiments.plots import plot_rate_against_travel, travel_points

    sweep = [_summary(0.2, (0.7, 0.9, 4.0), (0.6, 0.85, 3.0), (0.8, 0.95, 6.0)),
             _summary(0.05, (0.75, 0.95, 5.0), (0.7, 0.9, 4.5), (0.8, 0.95, 6.0))]
    pts = travel_points(sweep)  # rate at T_max, sorted by lambda
    assert pts["rl"] == [(0.05, 5.0, 0.95), (0.2, 4.0, 0.9)]
    assert pts["info_gain_cost"] == [(0.05, 4.5, 0.9), (0.2, 3.0, 0.85)]
    assert [p[2] for p in travel_points(sweep, t=2)["rl"]] == [0.75, 0.7]
    out = plot_rate_against_travel(sweep, tmp_path / "sweep.png")
    assert out.is_file() and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
