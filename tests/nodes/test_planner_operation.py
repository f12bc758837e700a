"""Operation that survives (issue 14): a failed episode is reported and the run goes on, steps are printed as
they happen, every run plots into its own folder, unknown parameter names are refused."""
from __future__ import annotations

import subprocess

import pytest
import rclpy
from rclpy.parameter import Parameter

from avr_interfaces import conversions as cv
from avr_nodes.nodes import overrides
from avr_nodes.nodes.common import ParameterError
from avr_nodes.nodes.planner import PlannerNode, make_graph_nodes, run
from support.nodes_harness import FakeSimulator, spinning, synthetic_components
from support.ros import REPO, TEST_DOMAIN_ID, installed

pytestmark = pytest.mark.ros


class FailingOnce(FakeSimulator):
    """Refuses the first move of the run (an error on avr/sim/status for its stamp), then works as usual."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.failed = False

    def on_move(self, msg):
        if not self.failed:
            self.failed = True
            self.pub_status.publish(cv.Status("error", "arm stuck (test)", msg.header).to_msg())
            return
        super().on_move(msg)


def _planner(parts, ctx, **params):
    return PlannerNode(parts, context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def test_a_failed_episode_is_reported_with_its_table_and_the_run_goes_on(ros_context, tmp_path):
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=FailingOnce)
    planner = _planner(parts, ros_context, step_timeout=10.0)
    lines: list[str] = []
    with spinning(ros_context, [*nodes, planner]):
        results = run(planner, 4, 3, "recognize", tmp_path, printer=lines.append)
    assert len(results.failures) == 1 and len(results) == 3 and not results.ok
    failed = results.failures[0]
    assert "view 2" in failed.reason and "simulator: arm stuck (test)" in failed.reason
    assert [s.t for s in failed.steps] == [1]
    # the failed episode's table so far (heading, header, its first view), then its reason
    at = lines.index(f"episode {failed.episode} (seed {failed.seed}) FAILED after 1 view: {failed.reason}")
    heading = max(i for i, line in enumerate(lines[:at]) if line.startswith(f"\nepisode {failed.episode} "))
    assert at - heading == 3 and lines[heading + 2].split()[:2] == ["1", "start"]
    # the later episodes ran to their decisions
    assert [r.episode for r in results] == [e for e in range(4) if e != failed.episode]
    assert all(r.decision is not None for r in results)
    assert f"summary: 4 episodes, 1 failed (episode {failed.episode})" in lines[-1]
    assert "of the 3 completed" in lines[-1]
    assert not (tmp_path / f"episode_{failed.episode:03d}.png").exists()


def test_each_step_is_reported_while_the_episode_runs(ros_context):
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=FakeSimulator)
    planner = _planner(parts, ros_context, step_timeout=10.0)
    seen: list[tuple[int, int, bool]] = []

    class Observer:
        def started(self, episode):
            seen.append((0, len(episode.steps), episode.decision is None))

        def stepped(self, episode, step):
            seen.append((step.t, len(episode.steps), episode.decision is None))

    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph()
        res = planner.run_episode(0, 3, observer=Observer())
    # told of every view as it was recorded, each before the episode had its decision
    assert seen == [(t, t, True) for t in range(len(res.steps) + 1)]
    assert res.decision is not None


@pytest.fixture
def planner_main(monkeypatch):
    """``planner`` main() in this process on the synthetic scenario, its simulator refusing the first move."""
    from avr_nodes.nodes import components
    from avr_nodes.nodes.planner import cli

    parts = synthetic_components()
    monkeypatch.setattr(components, "load", lambda *a, **k: parts)
    monkeypatch.setattr(cli, "install_signal_handlers", lambda: None)
    monkeypatch.setattr(cli, "make_graph_nodes", lambda parts, ctx, policy, scenario=None, **kw: make_graph_nodes(
        parts, ctx, "random", simulator_factory=FailingOnce, scenario=scenario, **kw))
    return cli.main


def test_the_command_exits_non_zero_after_a_failed_episode_and_plots_per_run(planner_main, tmp_path, capsys):
    out = tmp_path / "plots"
    common = ["--episodes", "3", "--seed", "3", "--step-timeout", "10", "--out", str(out)]
    assert planner_main([*common, "--runs-dir", str(tmp_path / "runs")]) == 1
    captured = capsys.readouterr()
    assert "FAILED after 1 view" in captured.out and "summary: 3 episodes, 1 failed" in captured.out
    assert "failed: view 2" in captured.err and "simulator: arm stuck (test)" in captured.err  # the error on stderr
    (bag,) = list((tmp_path / "runs").iterdir())
    (folder,) = list(out.iterdir())
    assert folder.name == bag.name  # the plots of the run sit in a folder named like its bag
    assert len(list(folder.glob("episode_*.png"))) == 2
    assert planner_main([*common, "--no-record"]) == 1  # a second run: a new folder, nothing overwritten
    folders = sorted(out.iterdir())
    assert len(folders) == 2 and folder in folders
    assert all(len(list(f.glob("episode_*.png"))) == 2 for f in folders)


def _context(*ros_args: str):
    ctx = rclpy.Context()
    rclpy.init(args=["test", "--ros-args", *ros_args], context=ctx, domain_id=TEST_DOMAIN_ID)
    return ctx


def test_an_unknown_parameter_name_is_refused_with_the_closest_one():
    from avr_nodes.nodes.termination import TerminationNode

    parts = synthetic_components()
    ctx = _context("-p", "step_timout:=5.0")
    try:
        with pytest.raises(ParameterError, match=r"^planner: unknown parameter 'step_timout' \(did you mean "
                                                 r"'step_timeout'\?\)"):
            PlannerNode(parts, context=ctx)
    finally:
        rclpy.shutdown(context=ctx)
    ctx = _context("-p", "n_particls:=5")  # the scenario's keys are candidates too
    try:
        with pytest.raises(ParameterError, match=r"termination: unknown parameter 'n_particls' \(did you mean "
                                                 r"'n_particles'\?\).*its parameters: future_margin_s, scenario"):
            TerminationNode(parts, context=ctx)
    finally:
        rclpy.shutdown(context=ctx)


def test_a_scenario_file_and_the_graphs_own_names_are_not_unknown():
    """cups.yaml's /** section (the scenario's keys) reaches every node; in one process a -p name counts as
    known when some node it was given to declares it, a node-specific name only when that node declares it."""
    parts = synthetic_components()
    ctx = _context("--params-file", str(REPO / "avr_nodes" / "config" / "cups.yaml"), "-p", "step_timeout:=5.0",
                   "-p", "policy:=random")
    try:
        with overrides.together() as checked:
            nodes = [_planner(parts, ctx), *make_graph_nodes(parts, ctx, None, simulator_factory=FakeSimulator)]
        assert len(checked) == 5 and nodes[0].params["step_timeout"] == 5.0  # the fake simulator declares nothing
        for n in nodes:
            n.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    ctx = _context("-p", "feature_extractor:step_timeout:=5.0")
    try:
        with pytest.raises(ParameterError, match=r"^feature_extractor: unknown parameter 'step_timeout'"):
            with overrides.together():
                make_graph_nodes(parts, ctx, "random", simulator_factory=FakeSimulator)
    finally:
        rclpy.shutdown(context=ctx)


def _run(exe: str, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    env, path = installed("avr_nodes", exe)
    return subprocess.run([str(path), *args], env=env, capture_output=True, text=True, timeout=timeout)


def test_installed_nodes_refuse_a_misspelt_parameter_in_one_line():
    out = _run("termination", "--ros-args", "--params-file", str(REPO / "avr_nodes" / "config" / "cups.yaml"),
               "-p", "step_timout:=5.0")
    assert out.returncode != 0
    assert out.stderr.strip().splitlines() == [
        "termination: unknown parameter 'step_timout': not declared by termination, rclpy would ignore it; its "
        "parameters: future_margin_s, scenario (and a parameter file's /** section may hold the scenario's keys)"], \
        out.stderr


@pytest.mark.sim
def test_installed_planner_refuses_a_misspelt_parameter(tmp_path):
    pytest.importorskip("pybullet")
    from avr_nodes.core.scenario import Scenario

    small = Scenario.load("cups").replace(model_azimuth_step_deg=10.0, n_particles=144, n_noisy=4, t_max=3)
    scenario = small.save(tmp_path / "cups.yaml")
    out = _run("planner", "--scenario", str(scenario), "--cache-dir", str(tmp_path / "cache"), "--policy",
               "random", "--no-record", "--no-plots", "--ros-args", "-p", "step_timout:=5.0")
    assert out.returncode == 1 and "Traceback" not in out.stderr, out.stderr
    (line,) = [x for x in out.stderr.splitlines() if "step_timout" in x]
    assert line.startswith("planner: unknown parameter 'step_timout' (did you mean 'step_timeout'?), given to "
                           "planner, simulator, feature_extractor"), line
    assert "\r" not in out.stderr  # no progress bar into a file
