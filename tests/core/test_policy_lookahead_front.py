"""tools/cost_front.py (issue 29): the lambda sweep's points and paired differences from episode
records, its table and plot, the experiment command of a lambda, and the argument checks."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from avr_nodes.experiments.records import EpisodeRecord

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("cost_front", ROOT / "tools" / "cost_front.py")
assert _spec is not None and _spec.loader is not None
cost_front = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(cost_front)

DECIDED = np.array(
    [[0.5, 0.5], [0.95, 0.05], [0.95, 0.05]]
)  # class 0, certain from the second view
OPEN = np.array([[0.5, 0.5], [0.6, 0.4], [0.4, 0.6]])  # never certain, class 1 at T_max


def records(probs: np.ndarray, travel: float, n: int = 6) -> list[EpisodeRecord]:
    """``n`` episodes of class 0 with the same probabilities, each move ``travel`` rad and 2 s."""
    return [
        EpisodeRecord(
            0, e, probs, seconds=1.5, travel_rad=np.full(2, travel), duration_s=np.full(2, 2.0)
        )
        for e in range(n)
    ]


def test_a_point_counts_travel_and_duration_until_the_decision():
    p = cost_front.point(records(DECIDED, 1.0), 0.9)
    assert p["rate_t_max"] == 1.0 and p["episodes"] == 6 and p["views"] == 2.0
    assert p["travel_rad"] == 1.0 and p["duration_s"] == 2.0  # one move before the decision
    q = cost_front.point(records(OPEN, 1.0), 0.9)
    assert (
        q["rate_t_max"] == 0.0 and q["views"] == 3.0 and q["travel_rad"] == 2.0
    )  # undecided: all moves
    lo, hi = q["rate_t_max_ci95"]
    assert lo == 0.0 and 0.0 < hi < 0.5  # Wilson, 0 of 6


def test_paired_differences_against_the_reference():
    mine, ref = records(DECIDED, 1.0), records(OPEN, 2.0)
    d = cost_front.against(mine, ref, 0.9)
    assert d["pairs"] == 6
    assert d["rate_t_max"]["difference"] == 1.0
    assert d["travel_rad"]["difference"] == pytest.approx(1.0 - 4.0)
    assert d["travel_ratio"] == pytest.approx(0.25)
    assert d["duration_s"]["difference"] == pytest.approx(2.0 - 4.0)
    assert cost_front.against(mine, [], 0.9) == {"pairs": 0}


def test_table_and_plot(tmp_path):
    per = {
        "info_gain_cost": cost_front.point(records(OPEN, 2.0), 0.9),
        "lookahead": cost_front.point(records(DECIDED, 1.0), 0.9),
    }
    per["lookahead"]["vs_info_gain_cost"] = cost_front.against(
        records(DECIDED, 1.0), records(OPEN, 2.0), 0.9
    )
    result = {
        "scenario": "s",
        "reference": "info_gain_cost",
        "threshold": 0.9,
        "lambdas": [0.1],
        "points": {"0.1": per},
    }
    text = cost_front.table(result)
    assert "| 0.1 | lookahead | 100.0 [" in text and "| 0.25 |" in text
    png = cost_front.plot(result, tmp_path / "front.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_command_of_a_lambda_and_the_argument_checks(tmp_path):
    ns = cost_front.parse(
        ["--lambdas", "0,0.05,0.1,0.2", "--out", str(tmp_path), "--set", "t_max=3"]
    )
    cmd = cost_front.experiment_command(ns, 0.05)
    assert cmd[cmd.index("--out") + 1] == str(tmp_path / "lambda_0.05")
    assert "travel_cost_per_rad=0.05" in cmd and "t_max=3" in cmd
    assert cmd[cmd.index("--policies") + 1] == "info_gain_cost,lookahead"
    assert "--seed-role" not in cmd
    held = cost_front.parse(["--out", str(tmp_path), "--seed-role", "held-out"])
    cmd = cost_front.experiment_command(held, 0.1)
    assert cmd[cmd.index("--seed-role") + 1] == "held-out"
    with pytest.raises(SystemExit):
        cost_front.parse(["--lambdas", "0.05,0.1,0.2", "--out", str(tmp_path)])  # fewer than 4
    with pytest.raises(SystemExit):
        cost_front.parse(["--policies", "lookahead,nope", "--out", str(tmp_path)])
    with pytest.raises(SystemExit):
        cost_front.parse(["--policies", "lookahead", "--out", str(tmp_path)])  # no reference in it
