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
