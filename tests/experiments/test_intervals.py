"""Wilson intervals of rates and paired intervals of differences (experiments.intervals) and their tables."""
from __future__ import annotations

import json

import numpy as np
import pytest

from avr_nodes import experiments as ex
from avr_nodes.experiments import EpisodeRecord
from avr_nodes.experiments.intervals import calibration, compare_settings, paired_difference, rate_intervals, wilson

FAKE = "test_experiment_harness:FakeSource"


def test_wilson_matches_the_closed_form():
    k, n, z = 37, 50, 1.959963984540054
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    assert wilson(k, n) == pytest.approx((centre - half, centre + half), abs=1e-9)
    lo, hi = wilson(0, 20)
    assert lo == pytest.approx(0.0, abs=1e-12) and 0.1 < hi < 0.2  # never the degenerate [0, 0] of Wald
    assert wilson(3, 0) is None
    with pytest.raises(ValueError, match="successes must lie in"):
        wilson(5, 4)


def test_rate_intervals_per_column_contain_the_rate():
    correct = np.array([[1, 1], [0, 1], [0, 1], [1, 0]], dtype=bool)
    cis = rate_intervals(correct)
    for t, ci in enumerate(cis):
        assert ci is not None and ci[0] <= correct[:, t].mean() <= ci[1]


def test_paired_difference_separates_a_real_difference_from_noise():
    rng = np.random.default_rng(0)
    a = rng.random(400) < 0.8
    b = a.copy()
    b[rng.choice(400, 60, replace=False)] = False  # b loses 60 (or fewer) of a's correct episodes
    d = paired_difference(a, b, binary=True)
    assert d.measured and d.low > 0 and d.p_value is not None and d.p_value < 1e-6
    same = paired_difference(a, a, binary=True)
    assert (same.difference, same.low, same.high, same.p_value) == (0.0, 0.0, 0.0, 1.0) and not same.measured
    noise = paired_difference(rng.random(100) < 0.5, rng.random(100) < 0.5, binary=True)
    assert noise.low < noise.difference < noise.high
    assert paired_difference(a, b, binary=True) == d  # seeded: the same records, the same interval
    with pytest.raises(ValueError, match="equal-length"):
        paired_difference(a, b[:10])


def _rec(c, e, correct_from, t_max=3, k=2, travel=None):
    probs = np.full((t_max, k), 0.5)
    for t in range(t_max):
        hit = t + 1 >= correct_from
        right = [0.95, 0.05] if c == 0 else [0.05, 0.95]  # certain of the true class
        wrong = [0.4, 0.6] if c == 0 else [0.6, 0.4]  # leaning to the other one, below the threshold
        probs[t] = right if hit else wrong
    return EpisodeRecord(c, e, probs, travel_rad=None if travel is None else np.full(t_max - 1, travel),
                         duration_s=None if travel is None else np.ones(t_max - 1))


def test_compare_settings_pairs_episodes_by_class_and_index():
    a = [_rec(c, e, 1, travel=1.0) for c in (0, 1) for e in range(10)]
    b = [_rec(c, e, 3 if e < 5 else 1, travel=2.0) for c in (0, 1) for e in range(10)][::-1]  # order must not matter
    comp = compare_settings(a, b, 0.9)
    assert comp["pairs"] == 20
    assert comp["rate_at_t"][0]["difference"] == pytest.approx(0.5)  # a right at t=1 in all, b in half
    assert comp["rate_at_t"][2]["difference"] == 0.0 and not comp["rate_at_t"][2]["measured"]
    assert comp["travel_rad"]["difference"] < 0  # a decides at once: no travel; b travels before deciding
    assert compare_settings(a, [_rec(0, 99, 1)], 0.9) == {"pairs": 0}


def test_the_summary_and_tables_carry_intervals_and_paired_differences(tmp_path):
    out = tmp_path / "run"
    assert ex.main(["--scenario", "cups", "--seed", "1", "--episodes-per-class", "20", "--out", str(out),
                    "--policies", "rl,random", "--gammas", "0", "--kernel-widths", "5", "--workers", "0",
                    "--no-progress", "--no-plots", "--source", FAKE]) == 0
    s = json.loads((out / "summary.json").read_text())
    for e in s["policies"].values():
        assert len(e["rate_at_t_ci95"]) == s["t_max"]
        assert all(lo <= r <= hi for r, (lo, hi) in zip(e["rate_at_t"], e["rate_at_t_ci95"]))
    comp = s["comparisons"]["rl(gamma=0,D=5)"]["random"]
    assert comp["pairs"] == 60 and len(comp["rate_at_t"]) == s["t_max"]
    assert {"decided", "wrong_at_decision", "bins"} <= set(s["policies"]["random"]["calibration"])
    text = (out / "tables.md").read_text()
    assert "## 95 % intervals" in text and "Unplanned (random)" in text and "wrong at certainty >= 0.9" in text


def test_calibration_counts_wrong_decisions_and_bins_the_terminal_certainty():
    recs = [_rec(0, e, 1) for e in range(8)]  # decided right at t = 1 with certainty 0.95
    wrong = np.tile([0.005, 0.995], (3, 1))  # class 0 decided as class 1 at once
    recs += [EpisodeRecord(0, 100 + e, wrong) for e in range(2)]
    recs += [_rec(1, 200, 9)]  # never certain: terminal certainty 0.6 at T_max, wrong
    cal = calibration(recs, 0.9)
    assert cal["decided"] == 10 and cal["wrong_at_decision"] == pytest.approx(0.2)
    lo, hi = cal["wrong_at_decision_ci95"]
    assert lo < 0.2 < hi and cal["allowed_wrong"] == pytest.approx(0.1)
    bins = {(b["low"], b["high"]): b for b in cal["bins"]}
    assert bins[(0.6, 0.7)]["episodes"] == 1 and bins[(0.6, 0.7)]["accuracy"] == 0.0
    assert bins[(0.95, 0.99)]["episodes"] == 8 and bins[(0.95, 0.99)]["accuracy"] == 1.0
    assert bins[(0.95, 0.99)]["mean_certainty"] == pytest.approx(0.95)
    assert bins[(0.99, 1.0)]["episodes"] == 2 and bins[(0.99, 1.0)]["accuracy"] == 0.0  # over-confident and wrong
