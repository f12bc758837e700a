"""The planner records and shows the move actually executed (from the reached camera poses) beside the commanded
one, and marks the moves whose commanded target left the elevation band (executed to the reflected pose)."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.core.types import Belief, PoseSpace
from avr_nodes.nodes.planner.records import GraphEpisode, GraphStep
from avr_nodes.nodes.planner.report import STEP_HEADER, TABLE_HEADER, format_step, print_episode

pytestmark = pytest.mark.ros  # avr_interfaces (message packages) through the records' Decision

SPACE = PoseSpace(2)


def _step(t: int, move, true_pose) -> GraphStep:
    b = Belief(("a", "b"), np.array([0, 1]), np.array([[0.0, 30.0], [90.0, 40.0]]), np.array([0.5, 0.5]), SPACE)
    return GraphStep(t, None if move is None else np.asarray(move, float), "a", 0.5, b.class_probabilities(), b,
                     None, None if true_pose is None else np.asarray(true_pose, float), None, t)


def test_the_executed_move_comes_from_the_reached_poses():
    ep = GraphEpisode(0, 0, "recognize", "a", np.array([350.0, 20.0]))
    ep.add(_step(1, None, [350.0, 20.0]))
    ep.add(_step(2, [20.0, 10.0], [11.0, 31.0]))  # noise only; the azimuth wraps
    ep.add(_step(3, [0.0, -30.0], [11.0, 19.0]))  # 31 - 30 = 1 -> reflected to 19
    ep.add(_step(4, [5.0, 5.0], None))  # no ground truth
    first, noisy, reflected, unknown = ep.steps
    assert first.executed_move is None and not first.left_band
    np.testing.assert_allclose(noisy.executed_move, [21.0, 11.0])
    assert not noisy.left_band
    np.testing.assert_allclose(reflected.executed_move, [0.0, -12.0])
    assert reflected.left_band
    assert unknown.executed_move is None and not unknown.left_band
    assert [s.t for s in ep.steps] == [1, 2, 3, 4]


def test_the_table_shows_the_executed_move_beside_the_commanded_one():
    ep = GraphEpisode(0, 0, "recognize", "a", np.array([40.0, 20.0]))
    ep.add(_step(1, None, [40.0, 20.0]))
    ep.add(_step(2, [10.0, -20.0], [50.5, 19.5]))  # 0 -> reflected to 20; reached with noise
    ep.add(_step(3, [10.0, 5.0], [61.0, 25.0]))
    assert STEP_HEADER.startswith(TABLE_HEADER) and STEP_HEADER.endswith("executed (deg)")
    start, reflected, plain = (format_step(s, "a") for s in ep.steps)
    assert "executed" not in start and "reflected" not in start
    assert reflected.endswith("[  +10.5,    -0.5]  reflected")
    assert "[  +10.0,   -20.0]" in reflected  # the commanded move stays in its column
    assert plain.endswith("[  +10.5,    +5.5]")
    from avr_interfaces import conversions as cv

    ep.decision = cv.Decision(0, "a", 0, 0.5, 3, "t_max", None, "a", None, cv.make_header(1, "avr_object"))
    lines: list[str] = []
    print_episode(ep, lines.append)
    assert lines[1] == STEP_HEADER and lines[3] == reflected
    assert len(STEP_HEADER) == len(plain)  # the columns line up
