"""Spoofed and flooded announcements on ``avr/node_info`` (issue 32, items 3 and 4), sent from another process.

A copy of a node's announcement with other settings is refused (its fingerprint is not the hash of its settings);
a second, self-consistent announcement under a node name of the graph is a conflict, reported as such while its
sender is there and forgotten once it has left (a fresh planner is not refused either); announcements of names
no publisher in the graph has are never counted and are forgotten; a flood of huge announcements is refused
before it is parsed and leaves the planner's memory bounded."""
from __future__ import annotations

import gc
import threading
import time

import outsider
import pytest
from rclpy.parameter import Parameter

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.nodes.announcements import MAX_KEPT
from avr_nodes.nodes.consistency import fingerprint
from avr_nodes.nodes.planner import PlannerNode, StepError, make_graph_nodes
from avr_nodes.nodes.termination import TerminationNode
from support.nodes_harness import FakeSimulator, spinning, synthetic_components

pytestmark = pytest.mark.ros

#: render settings as a scenario gives them to the planner (what it expects the simulator to announce)
SCENARIO_SIM = {"fixed_elevation_deg": 20.0, "radius": 0.6, "width": 16, "height": 16, "seed": 0}


def _until(condition, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.02)
    return bool(condition())


def _planner(parts, ctx):
    return PlannerNode(parts, context=ctx, parameter_overrides=[Parameter("step_timeout", value=10.0)])


def _announcement(info: cv.NodeInfo) -> dict:
    return {"topic": topics.NODE_INFO.name, "data": info.to_msg().data}


def _rss_bytes() -> int:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmRSS:"))


def test_a_copy_of_the_simulators_announcement_with_other_settings_is_refused(ros_context_factory):
    domain = outsider.domain(61)
    ctx = ros_context_factory(domain)
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ctx, "random", simulator_factory=FakeSimulator)
    real = {**SCENARIO_SIM, "fixed_elevation_deg": 30.0}  # a simulator the planner refuses on its own
    announce = topics.create_publisher(nodes[0], topics.NODE_INFO)
    announce.publish(cv.NodeInfo("simulator", "simulator", "", fingerprint(real), real).to_msg())
    planner = _planner(parts, ctx)
    planner.graph_check.simulator = dict(SCENARIO_SIM)
    with spinning(ctx, [*nodes, planner]):
        with pytest.raises(StepError, match=r"\n  simulator: fixed_elevation_deg: ours 20.0 / theirs 30.0\n"):
            planner.wait_for_graph(timeout=10.0)
        # the same node name, role and fingerprint, but the settings the planner wants to see
        spoof = cv.NodeInfo("simulator", "simulator", "", fingerprint(real), dict(SCENARIO_SIM))
        hostile = outsider.spawn({"node": "hostile", "wait_for": {topics.NODE_INFO.name: 1},
                                  "messages": [_announcement(spoof)], "stay": True}, domain)
        try:
            assert outsider.wait_sent(hostile) == 1
            assert _until(lambda: planner.dropped["refused"] == 1), "the copy was not refused"
            with pytest.raises(StepError, match=r"\n  simulator: fixed_elevation_deg: ours 20.0 / theirs 30.0\n"):
                planner.run_episode(0, 1)  # still the real simulator's settings: refused
        finally:
            outsider.leave(hostile)
    assert planner.graph_check.announcements.counts == {"refused": 1}


def test_a_second_termination_is_a_conflict_while_its_sender_is_there_and_forgotten_after(ros_context_factory):
    domain = outsider.domain(63)
    ctx = ros_context_factory(domain)
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ctx, "random", simulator_factory=FakeSimulator)
    termination = next(n for n in nodes if isinstance(n, TerminationNode))
    planner = _planner(parts, ctx)
    with spinning(ctx, [*nodes, planner]) as ex:
        planner.wait_for_graph()
        assert planner.run_episode(0, 1).decision is not None
        real = termination.node_info
        other = {**real.settings, "t_max": 4}
        forged = cv.NodeInfo("termination", "termination", "cups", "0123456789abcdef", real.settings)
        consistent = cv.NodeInfo("termination", "termination", "cups", fingerprint(other), other)
        stranger = cv.NodeInfo("stranger", "termination", "cups", fingerprint(other), other)  # in no node list
        planner.graph_check.announcements.grace_s = 0.5
        hostile = outsider.spawn({"node": "hostile", "wait_for": {topics.NODE_INFO.name: 1}, "stay": True,
                                  "messages": [_announcement(forged), _announcement(consistent),
                                               _announcement(stranger)]}, domain)
        try:
            assert outsider.wait_sent(hostile) == 3
            assert _until(lambda: len(planner.graph_check.present()) == 5)  # the four nodes and the second one
            assert planner.dropped["refused"] == 1  # the forged fingerprint
            assert "stranger" not in {i.node for i in planner.graph_check.present()}
            with pytest.raises(StepError, match=r"termination is announced on 'avr/node_info' with 2 different "
                                                r"settings, a conflict .*t_max: ours 5 / theirs 4"):
                planner.run_episode(1, 2)
        finally:
            outsider.leave(hostile)  # the sender leaves: what it said is forgotten
        assert _until(lambda: len(planner.graph_check.present()) == 4 and not planner.graph_check.silent())
        assert planner.graph_check.announcements.counts["rebuilt"] >= 1
        assert planner.run_episode(2, 3).decision is not None
        ex.remove_node(planner)
        planner.destroy_node()
        fresh = _planner(parts, ctx)  # a planner started after the sender left is not refused
        ex.add_node(fresh)
        fresh.wait_for_graph()
        assert fresh.run_episode(3, 4).decision is not None


def test_a_conflict_from_a_sender_that_leaves_is_waited_out_not_the_end_of_the_run(
        ros_context_factory):
    """The run loop checks the graph after a failed episode (``wait_for_graph``); a second
    termination announced by a process that leaves a moment later must not end the run there (the
    hostile soak lost 147 of 200 episodes so: the check refused the conflict at once)."""
    domain = outsider.domain(94)
    ctx = ros_context_factory(domain)
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ctx, "random", simulator_factory=FakeSimulator)
    termination = next(n for n in nodes if isinstance(n, TerminationNode))
    planner = _planner(parts, ctx)
    with spinning(ctx, [*nodes, planner]):
        planner.wait_for_graph()
        other = {**termination.node_info.settings, "t_max": 4}
        second = cv.NodeInfo("termination", "termination", "cups", fingerprint(other), other)
        hostile = outsider.spawn({"node": "hostile", "wait_for": {topics.NODE_INFO.name: 1},
                                  "stay": True, "messages": [_announcement(second)]}, domain)
        try:
            assert outsider.wait_sent(hostile) == 1
            assert _until(lambda: planner.graph_check.announcements.conflicts())
            with pytest.raises(StepError, match=r"termination is announced on 'avr/node_info' "
                                                r"with 2 different settings, a conflict"):
                planner.run_episode(0, 1)  # refused while its sender is there
            leaving = threading.Timer(1.0, outsider.leave, (hostile,))
            leaving.start()
            planner.wait_for_graph(timeout=20.0)  # waits until the sender has left
            leaving.join()
        finally:
            outsider.leave(hostile)
        assert not planner.graph_check.announcements.conflicts()
        assert planner.run_episode(1, 2).decision is not None


def test_a_flood_of_announcements_keeps_the_planners_memory_bounded(ros_context_factory):
    """The valid flood reaches the planner's callback only in part when its executor lags (nice'd,
    a loaded CI runner): the DDS reader keeps ``topics.NODE_INFO.reader_depth`` unread
    announcements and the writer's ``wait_for_all_acked`` waits for that history, not for the
    callback, so the oldest are overwritten. Hence the test counts what was taken (at least
    ``reader_depth``, the history's last ones), not what was sent, and bounds the kept
    announcements below ``reader_depth`` so that the bound is exercised however slow the executor
    (``MAX_KEPT`` equals ``reader_depth``: with it, a run that took only 64 forgot none)."""
    domain = outsider.domain(67)
    ctx = ros_context_factory(domain)
    planner = _planner(synthetic_components(), ctx)
    kept = planner.graph_check.announcements
    kept.grace_s = 3600.0  # strangers are kept as long as the bound lets them
    kept.max_kept = MAX_KEPT // 4
    depth = topics.NODE_INFO.reader_depth
    assert kept.max_kept < depth
    with spinning(ctx, [planner]):
        planner.graph_check.present()
        gc.collect()
        before = _rss_bytes()
        huge = outsider.spawn({"node": "hostile", "wait_for": {topics.NODE_INFO.name: 1},
                               "flood": {"count": 150, "chars": 900_000}}, domain)
        assert outsider.wait_sent(huge, timeout=120) == 150
        outsider.leave(huge)
        # all taken (refused before parsed): a 900 KB write is slower than a refusal, none is lost
        assert _until(lambda: planner.dropped["refused"] == 150, timeout=30), planner.dropped
        gc.collect()
        grown = _rss_bytes() - before
        assert grown < 40 * 2**20, f"the planner grew by {grown / 2**20:.0f} MB for 150 refused announcements"
        many = outsider.spawn({"node": "hostile", "wait_for": {topics.NODE_INFO.name: 1},
                               "flood": {"count": 2 * MAX_KEPT, "chars": 1000, "valid": True}}, domain)
        assert outsider.wait_sent(many) == 2 * MAX_KEPT
        outsider.leave(many)
        assert _until(lambda: kept.taken >= depth, timeout=30), kept.taken
        with kept._lock:  # no refresh ran since: every taken announcement is kept or was forgotten
            taken, forgotten, held = kept.taken, kept.counts.get("forgotten", 0), len(kept)
        assert held == kept.max_kept and forgotten == taken - held, (taken, forgotten, held)
        assert planner.graph_check.present() == []  # no stranger counts
        assert len(kept) <= kept.max_kept
