"""The graph's one executor (``planner.bringup.GraphSpinner``, rclpy's EventsExecutor) and the nodes host
(``python -m avr_nodes.nodes.planner.bringup``): behaviour only; the speed is measured by bench/bench_nodes.py."""
from __future__ import annotations

import subprocess
import sys
import threading
import time
from contextlib import contextmanager

import pytest
import test_nodes_cups
from test_nodes_cups import cups  # noqa: F401  (the module-scoped cups fixture)

from avr_nodes.nodes.planner import PlannerNode, bringup
from avr_nodes.nodes.planner.bringup import EXECUTOR_KINDS, GraphSpinner
from support.ros import installed

pytestmark = [pytest.mark.ros]


def test_unknown_executor_kind_is_refused_with_the_choices(ros_context):
    with pytest.raises(ValueError, match="events"):
        GraphSpinner(ros_context, kind="fast")


class _RecordingExecutor:
    """Stands in for the EventsExecutor: records how it is spun."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, float | None]] = []
        self.nodes: list[object] = []
        self.shut = False

    def add_node(self, node: object) -> None:
        self.nodes.append(node)

    def spin(self) -> None:  # busy-waits in rclpy 7.1.6 (bringup's docstring): must never be called
        self.calls.append(("spin", None))

    def spin_until_future_complete(self, future: object, timeout_sec: float | None = None) -> None:
        self.calls.append(("slice", timeout_sec))
        time.sleep(0.01)

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        self.shut = True
        return True


def test_events_executor_is_spun_in_bounded_slices_never_with_spin(ros_context, monkeypatch):
    fake = _RecordingExecutor()
    monkeypatch.setattr(bringup, "make_executor", lambda context, kind="events": fake)
    spinner = GraphSpinner(ros_context, ["a node"])
    with spinner:
        deadline = time.monotonic() + 5.0
        while len(fake.calls) < 3 and time.monotonic() < deadline:
            time.sleep(0.01)
    assert fake.nodes == ["a node"] and fake.shut
    assert spinner._thread is not None and not spinner._thread.is_alive()  # stop() joined it
    assert fake.calls and all(kind == "slice" and t is not None and 0 < t <= 1.0 for kind, t in fake.calls)


@pytest.mark.parametrize("kind", EXECUTOR_KINDS)
def test_a_publisher_in_another_thread_is_never_starved(ros_context, kind):
    """The planner publishes from its own thread while the executor spins: every message arrives (with
    EventsExecutor.spin() the publisher's thread starved on the event queue's mutex: the reported hang)."""
    from rclpy.node import Node
    from std_msgs.msg import String

    from avr_interfaces import qos

    got: list[str] = []
    done = threading.Event()
    sub_node = Node("speed_sub", context=ros_context)
    pub_node = Node("speed_pub", context=ros_context)

    def on_msg(msg: String) -> None:
        got.append(msg.data)
        if len(got) == 200:
            done.set()

    sub_node.create_subscription(String, "speed_probe", on_msg, qos.LOCKSTEP)
    pub = pub_node.create_publisher(String, "speed_probe", qos.LOCKSTEP)
    try:
        with GraphSpinner(ros_context, [sub_node, pub_node], kind):
            deadline = time.monotonic() + 10.0
            while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
                time.sleep(0.01)
            for i in range(200):  # lock-step like the planner: the next only after the answer
                pub.publish(String(data=str(i)))
                deadline = time.monotonic() + 10.0
                while len(got) <= i and time.monotonic() < deadline:
                    time.sleep(0.0005)
            assert done.wait(10.0)
    finally:
        sub_node.destroy_node()
        pub_node.destroy_node()
    assert got == [str(i) for i in range(200)]


@contextmanager
def _graph_spinner(context, nodes):
    """``support.nodes_harness.spinning`` on the planner's executor (GraphSpinner) instead of a
    MultiThreadedExecutor."""
    spinner = GraphSpinner(context, nodes)
    try:
        with spinner:
            yield spinner
        assert spinner.error is None
    finally:
        for n in nodes:
            n.destroy_node()


@pytest.mark.sim
def test_graph_on_the_events_executor_matches_the_core_episode_runner(cups, ros_context, monkeypatch):  # noqa: F811
    """Same seeds, the graph on GraphSpinner: the same moves, reached poses, views and decisions as core
    run_episode on a Simulator of the same settings (test_nodes_cups' comparison, on this executor)."""
    monkeypatch.setattr(test_nodes_cups, "spinning", _graph_spinner)
    test_nodes_cups.test_cups_graph_matches_the_core_episode_runner(cups, ros_context)


@pytest.mark.sim
def test_nodes_host_process_serves_a_planner_in_this_process(cups, ros_context, tmp_path):  # noqa: F811
    """``python -m avr_nodes.nodes.planner.bringup`` hosts the simulator and the four recognition nodes in its
    own process (the bench's two-process figure); the planner here completes episodes against it and the
    host says it is ready and stops cleanly on SIGTERM."""
    pipe, parts = cups
    env, _ = installed("avr_nodes", "planner", AVR_CACHE_DIR=str(pipe.cache_dir))
    scenario_file = pipe.scenario.save(tmp_path / "cups.yaml")  # same name and settings: the cached model
    host = subprocess.Popen([sys.executable, "-m", "avr_nodes.nodes.planner.bringup", "--scenario",
                             str(scenario_file), "--policy", "random"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    planner = PlannerNode(parts, context=ros_context)
    try:
        with GraphSpinner(ros_context, [planner]):
            planner.wait_for_graph(timeout=90.0)
            results = [planner.run_episode(i, seed) for i, seed in enumerate((0, 1))]
    finally:
        planner.destroy_node()
        host.terminate()
        try:
            out, err = host.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            host.kill()
            out, err = host.communicate()
    for res in results:
        assert res.decision is not None and res.decision.views == len(res.steps) >= 1
        assert all(s.true_pose is not None for s in res.steps)
        # the simulator's arm travel, from the other process, with every capture (none for the first)
        assert res.steps[0].travel_rad == 0.0 and res.steps[0].duration_s == 0.0
        assert all(s.travel_rad is not None and s.travel_rad > 0.0 and s.duration_s > 0.0 for s in res.steps[1:])
        assert res.travel_rad == pytest.approx(sum(s.travel_rad for s in res.steps))
    assert "bringup: ready" in out and "random" in out, out
    assert "Traceback" not in err, err
    assert host.returncode in (0, -15, 143), (host.returncode, err)
