"""The graph on the cups scenario (tmp cache): avr_sim's simulator node (pybullet arm) and the
scenario pipeline's model, likelihood, trained kernel-Q policy and termination in the nodes, one process."""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.nodes import components
from avr_nodes.nodes.planner import PlannerNode, make_graph_nodes
from support.nodes_harness import quick_cups, spinning
from support.ros import installed

pytestmark = [pytest.mark.ros, pytest.mark.sim]

#: seeds (true classes A1, A2, B2) whose episodes the test setup gets right (its N_R = 2 base errs on 4 of the
#: seeds 0-11: 2, 4, 6 and 10)
CORRECT_SEEDS = (0, 1, 3)


@pytest.fixture(scope="module")
def cups(tmp_path_factory):
    pytest.importorskip("pybullet")
    pipe = quick_cups(tmp_path_factory.mktemp("cache"))
    yield pipe, components.from_pipeline(pipe)
    pipe.close()


def _core_simulator(parts):
    """A ROS-free Simulator with exactly the simulator node's settings."""
    from avr_sim.simulator import Simulator, simulator_arguments

    return Simulator(**simulator_arguments(parts.simulator_settings))



def test_full_cups_episodes_reach_the_true_class(cups, ros_context):
    _, parts = cups
    nodes = make_graph_nodes(parts, ros_context, "rl")
    assert type(nodes[0]).__name__ == "SimulatorNode"
    planner = PlannerNode(parts, context=ros_context)
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph()
        results = [planner.run_episode(i, seed) for i, seed in enumerate(CORRECT_SEEDS)]
    for res in results:
        assert res.decision.class_name == res.true_class, res.decision
        assert res.decision.views == len(res.steps) <= parts.termination.t_max
        assert res.steps[-1].pose_error is not None  # ground truth from the simulator node


def test_cups_graph_matches_the_core_episode_runner(cups, ros_context):
    """Same seeds: the same moves, views and decision as core run_episode on a Simulator of the same settings."""
    from avr_nodes.core.episode import run_episode

    _, parts = cups
    nodes = make_graph_nodes(parts, ros_context, "rl")
    planner = PlannerNode(parts, context=ros_context)
    seeds = (0, 5)
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph()
        graph = [planner.run_episode(i, seed) for i, seed in enumerate(seeds)]
    policy = parts.make_policy("rl")
    env = _core_simulator(parts)
    try:
        for i, (seed, g) in enumerate(zip(seeds, graph)):
            cls, start = parts.episode_start(seed, i)
            rngs = parts.episode_rngs(seed)
            env.rng = np.random.default_rng(rngs["env_seed"])
            core = run_episode(env, parts.likelihood, parts.make_filter(rngs["fusion"]), policy, parts.termination,
                               cls, start, rngs["policy"])
            assert len(g.steps) == core.n_views
            np.testing.assert_allclose(np.array(g.moves).reshape(-1, 1), core.actions, atol=1e-6)
            np.testing.assert_allclose([s.true_pose[0] for s in g.steps], [s.true_pose[0] for s in core.steps],
                                       atol=1e-6)
            assert g.decision.class_name == parts.class_names[core.final.top_class]
            assert g.decision.reason == core.reason
            assert abs(g.decision.certainty - core.final.certainty) < 1e-9
    finally:
        env.close()


def test_simulator_executable_in_another_process_completes_an_episode(cups, ros_context):
    """avr_sim's installed ``simulator`` in its own process (found through the ament index like ``ros2 run``),
    the rest of the graph here; localhost discovery on the run's ROS_DOMAIN_ID."""
    import subprocess


    pipe, parts = cups
    env, exe = installed("avr_sim", "simulator", AVR_CACHE_DIR=str(pipe.cache_dir))
    sim = subprocess.Popen([str(exe), *parts.simulator_ros_args()], env=env, stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE, text=True)
    try:
        nodes = make_graph_nodes(parts, ros_context, "rl", with_simulator=False)
        planner = PlannerNode(parts, context=ros_context)
        with spinning(ros_context, [*nodes, planner]):
            planner.wait_for_graph(timeout=60.0)
            res = planner.run_episode(0, CORRECT_SEEDS[0])
        assert res.decision is not None and res.decision.views == len(res.steps) >= 1
        assert res.decision.class_name == res.true_class
        assert all(s.true_pose is not None for s in res.steps)
    finally:
        sim.terminate()
        try:
            _, err = sim.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            sim.kill()
            _, err = sim.communicate()
    assert "Traceback" not in err, err


def test_planner_executable_coordinates_nodes_in_another_process(cups, ros_context, tmp_path):
    """``planner --coordinator-only`` (installed executable, own process) drives the nodes hosted here."""
    import subprocess


    pipe, parts = cups
    env, exe = installed("avr_nodes", "planner")
    scenario_file = pipe.scenario.save(tmp_path / "cups.yaml")  # same name and settings: the cached model
    nodes = make_graph_nodes(parts, ros_context, "rl")
    with spinning(ros_context, nodes):
        out = subprocess.run([str(exe), "--coordinator-only", "--scenario", str(scenario_file), "--cache-dir",
                              str(pipe.cache_dir), "--seed", str(CORRECT_SEEDS[0]), "--mode", "evaluate", "--out",
                              str(tmp_path / "png"),
                              "--runs-dir", str(tmp_path / "runs")],
                             env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "decision: A1" in out.stdout and "correct" in out.stdout, out.stdout
    bags = list((tmp_path / "runs").iterdir())  # the run was recorded (docs/bags.md)
    assert len(bags) == 1 and f"bag: {bags[0]}" in out.stdout
    assert (tmp_path / "png" / bags[0].name / "episode_000.png").is_file()  # the run's plots: named like its bag
    from avr_nodes.bags import open_bag

    custom = open_bag(bags[0]).custom_data  # the effective settings, not the options left out
    assert custom["mode"] == "evaluate" and custom["policy"] == "external", custom


def test_planner_executable_trains_then_recognizes_with_that_experience(cups, tmp_path):
    """``planner --mode train`` (whole graph in its process) writes an experience base; a recognize run loads it."""
    import subprocess

    from avr_nodes.core.experience import ExperienceBase

    pipe, _ = cups
    env, exe = installed("avr_nodes", "planner")
    scenario_file = pipe.scenario.save(tmp_path / "cups.yaml")
    experience = tmp_path / "graph_experience.npz"
    common = ["--scenario", str(scenario_file), "--cache-dir", str(pipe.cache_dir), "--experience-file",
              str(experience), "--no-plots"]
    train = subprocess.run([str(exe), "--mode", "train", "--episodes", "2", *common, "--runs-dir",
                            str(tmp_path / "runs")], env=env, capture_output=True, text=True, timeout=120)
    assert train.returncode == 0, train.stderr
    from avr_nodes.bags import open_bag

    (bag,) = list((tmp_path / "runs").iterdir())
    custom = open_bag(bag).custom_data
    assert custom["mode"] == "train" and custom["policy"] == "random", custom
    assert f"experience base written: {experience}" in train.stdout
    base = ExperienceBase.load(experience)
    assert 0 < base.size <= 2 * (pipe.scenario.t_max - 1)  # each episode ends at the class certainty
    recognize = subprocess.run([str(exe), "--seed", "1", *common, "--no-record"], env=env, capture_output=True,
                               text=True, timeout=120)
    assert recognize.returncode == 0, recognize.stderr
    assert f"loading the experience base of scenario cups from {experience}" in recognize.stderr
    assert "decision:" in recognize.stdout
