"""Reliability across processes: the simulator process killed mid-episode, then started again.

avr_sim's installed ``simulator`` and avr_nodes' installed ``planner --coordinator-only`` run as
processes of their own (the planner's next episode, after the restart, runs in a planner node here) (found through the ament index like ``ros2 run``, tools/ros2_run.py); the
feature_extractor, belief_fusion, viewpoint_policy and termination nodes run here on the test's
context. A tiny cups scenario (16x16 views, 30-degree model grid) in a tmp cache keeps it fast; its
certainty threshold of 1.0 keeps the episode going until the simulator is killed.
"""
from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest

from avr_interfaces import topics
from support.nodes_harness import spinning
from support.reliability_harness import Probe
from support.ros import offset_domain

pytestmark = [pytest.mark.ros, pytest.mark.sim]

STEP_TIMEOUT = 6.0
#: a ROS domain of this test's own (neither the run's nor support.ros.other_domain_id()): the killed process's DDS
#: endpoints linger until their lease expires and must not be seen by the tests that follow
DOMAIN_ID = offset_domain(49)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    pytest.importorskip("pybullet")
    ros2_run = pytest.importorskip("ros2_run")
    from avr_nodes.assembly import Pipeline
    from avr_nodes.core.scenario import Scenario
    from avr_nodes.nodes import components

    try:
        env = ros2_run.workspace_env()
    except FileNotFoundError as err:
        pytest.skip(str(err))
    root = tmp_path_factory.mktemp("tiny")
    scenario = Scenario.load("cups").replace(
        name="tiny", image_width=16, image_height=16, model_azimuth_step_deg=30.0, n_components=4,
        likelihood="gibbs", gibbs_mu=1.0, n_noisy=0, n_particles=120, t_max=12, certainty_threshold=1.0,
        policy="random")
    pipe = Pipeline(scenario, cache_dir=root / "cache", progress=False)
    parts = components.from_pipeline(pipe)
    env.update(ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               AVR_CACHE_DIR=str(pipe.cache_dir))
    yield {"pipe": pipe, "parts": parts, "env": env, "ros2_run": ros2_run,
           "scenario_file": scenario.save(root / "tiny.yaml")}
    pipe.close()


def _start_simulator(t) -> subprocess.Popen:
    exe = t["ros2_run"].find_executable("avr_sim", "simulator", t["env"])
    return subprocess.Popen([str(exe), *t["parts"].simulator_ros_args()], env=t["env"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)


def _start_planner(t, seed: int, runs_dir) -> subprocess.Popen:
    exe = t["ros2_run"].find_executable("avr_nodes", "planner", t["env"])
    return subprocess.Popen([str(exe), "--coordinator-only", "--scenario", str(t["scenario_file"]), "--cache-dir",
                             str(t["pipe"].cache_dir), "--seed", str(seed), "--no-plots", "--step-timeout",
                             str(STEP_TIMEOUT), "--runs-dir", str(runs_dir)], env=t["env"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _stop(proc: subprocess.Popen) -> str:
    """Ctrl-C (a clean DDS goodbye), then wait; kill only if it does not end."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    return err or ""


def test_simulator_killed_mid_episode_then_restarted(tiny, ros_context_factory, tmp_path):
    from rclpy.parameter import Parameter

    from avr_nodes.nodes.planner import PlannerNode, make_graph_nodes

    ros_context = ros_context_factory(DOMAIN_ID)
    nodes = make_graph_nodes(tiny["parts"], ros_context, "random", with_simulator=False)
    probe = Probe(ros_context, watched=(topics.IMAGE, topics.SIM_STATUS))
    sim = _start_simulator(tiny)
    planner = None
    try:
        with spinning(ros_context, [*nodes, probe.node]) as ex:
            planner = _start_planner(tiny, seed=0, runs_dir=tmp_path / "runs")
            deadline = time.monotonic() + 60
            while not probe.got[topics.IMAGE.name] and time.monotonic() < deadline and planner.poll() is None:
                time.sleep(0.01)
            assert probe.got[topics.IMAGE.name], f"no image before the kill: {planner.poll()} {_stop(planner)}"
            os.kill(sim.pid, signal.SIGKILL)  # mid-episode: the planner is waiting for the next capture
            killed = time.monotonic()
            sim.wait(timeout=10)
            # start the simulator again at once: it never saw the move the planner waits for, so that step still
            # times out, while the new process gets ready in the meantime
            n_status = len(probe.got[topics.SIM_STATUS.name])
            sim = _start_simulator(tiny)
            out, err = planner.communicate(timeout=STEP_TIMEOUT + 60)
            waited = time.monotonic() - killed
            assert planner.returncode == 1, (out, err)
            assert "no message on 'avr/image'" in err and "simulator node" in err, err
            assert "Traceback" not in err, err
            assert "decision:" not in out
            assert waited < STEP_TIMEOUT + 30  # it gave up after one step timeout, it did not hang
            # the planner's bag of the failed run is closed and readable: the first capture, no decision
            from avr_nodes import bags

            (bag,) = (tmp_path / "runs").iterdir()
            counts = bags.message_counts(bag)
            assert counts.get("/avr/image", 0) >= 1 and counts.get("/avr/episode") == 1, counts
            assert "/avr/decision" not in counts

            # the restarted simulator: the next episode runs to its end (planner node here, same scenario and cache)
            n_before = len(probe.got[topics.IMAGE.name])
            # the killed process's endpoints linger until their DDS lease expires, so the subscriber counts of
            # wait_for_graph do not show the new process: its latched "ready" status does
            deadline = time.monotonic() + 60
            while len(probe.got[topics.SIM_STATUS.name]) == n_status and time.monotonic() < deadline:
                time.sleep(0.02)
            since = [s.message for s in probe.status()[n_status:]]
            assert any("simulator ready" in m for m in since), f"no 'ready' from the new process; statuses since: {since}"
            coordinator = PlannerNode(tiny["parts"], context=ros_context,
                                      parameter_overrides=[Parameter("step_timeout", value=STEP_TIMEOUT)])
            ex.add_node(coordinator)
            coordinator.wait_for_graph(timeout=60.0)
            try:
                res = coordinator.run_episode(1, 1)
            except Exception as err:  # what the graph looked like: it failed in 2 of about 6 fresh-clone runs
                seen = {t: coordinator.count_publishers(t) for t in (topics.IMAGE.name, topics.SIM_STATUS.name)}
                raise AssertionError(f"episode after the restart failed: {err}; publishers seen {seen}; images "
                                     f"since {len(probe.got[topics.IMAGE.name]) - n_before}; statuses {since}") from err
            assert res.decision is not None and res.decision.views == 12 and res.decision.reason == "t_max"
            assert all(s.true_pose is not None for s in res.steps)  # ground truth from the new process
            assert len(probe.got[topics.IMAGE.name]) - n_before == 12
            ex.remove_node(coordinator)
            coordinator.destroy_node()
    finally:
        if planner is not None:
            _stop(planner)
        err = _stop(sim)
    assert "Traceback" not in err, err
