"""The graph equals the core in 2-D: for the same seeds, the in-process graph (avr_sim's simulator node and the
four recognition nodes, driven by the planner) and ``core.episode.run_episode`` on a ``Simulator`` with the
simulator node's settings give the same moves, views, reached poses and decisions.

Small-model variants of the two 2-D scenarios (tmp cache): figures (PCA, Gibbs, image noise) and clutter
(wavelet features with the shift search, object shift, mild background), 32x32 images, coarse model grids, few
particles. The seeds are chosen so that moves leave the elevation band (the policy plans from the believed
pose, the camera is at the true one): the simulator executes them to the reflected pose, the core's one rule
(``PoseSpace.wrap``); until that rule the simulator refused them and the graph's episode failed.
"""
from __future__ import annotations

import numpy as np
import pytest

from avr_nodes.nodes import components
from avr_nodes.nodes.planner import PlannerNode, make_graph_nodes
from avr_nodes.nodes.planner.records import GraphEpisode
from support.nodes_harness import spinning

pytestmark = [pytest.mark.ros, pytest.mark.sim]

#: the scenarios' small variants (the calibrated Gibbs mu of each variant, fixed: no calibration renders)
SMALL = {
    "figures": dict(image_width=32, image_height=32, model_azimuth_step_deg=22.5, model_elevation_step_deg=10.0,
                    n_components=8, gibbs_mu=0.075, n_particles=400, t_max=5),
    "clutter": dict(image_width=32, image_height=32, model_azimuth_step_deg=45.0, model_elevation_step_deg=35.0,
                    gibbs_mu=0.0055, n_particles=400, t_max=4, n_train_episodes=1, ekl_azimuth_step_deg=10.0,
                    ekl_elevation_step_deg=10.0),
}
#: (scenario, policy, seeds): several views per episode; in every case some move leaves the band
CASES = [("figures", "random", (20, 52)), ("figures", "info_gain", (2, 5)), ("clutter", "random", (3, 9)),
         ("clutter", "rl", (5, 3))]


@pytest.fixture(scope="module")
def scenarios(tmp_path_factory):
    pytest.importorskip("pybullet")
    from avr_nodes.assembly import Pipeline
    from avr_nodes.core.scenario import Scenario

    pipes = {name: Pipeline(Scenario.load(name).replace(**small), cache_dir=tmp_path_factory.mktemp(name),
                            progress=False) for name, small in SMALL.items()}
    yield {name: components.from_pipeline(pipe) for name, pipe in pipes.items()}
    for pipe in pipes.values():
        pipe.close()


def _left_band(space, poses: list[np.ndarray], moves: list[np.ndarray]) -> list[bool]:
    """Per move: did the commanded target (reached pose + move) leave the band?"""
    return [not space.contains(p + m) for p, m in zip(poses, moves)]


@pytest.mark.parametrize(("scenario", "policy", "seeds"), CASES, ids=[f"{s}-{p}" for s, p, _ in CASES])
def test_the_graph_gives_the_cores_moves_and_decisions(scenarios, ros_context, scenario, policy, seeds):
    from avr_nodes.core.episode import run_episode
    from avr_sim.simulator import Simulator, simulator_arguments

    parts = scenarios[scenario]
    space = parts.space
    assert space.dims == 2
    nodes = make_graph_nodes(parts, ros_context, policy)
    planner = PlannerNode(parts, context=ros_context)
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph()
        graph = [planner.run_episode(i, seed) for i, seed in enumerate(seeds)]
    core_policy = parts.make_policy(policy)
    env = Simulator(**simulator_arguments(parts.simulator_settings))
    n_left = 0
    try:
        for i, (seed, g) in enumerate(zip(seeds, graph)):
            cls, start = parts.episode_start(seed, i)
            rngs = parts.episode_rngs(seed)
            env.rng = np.random.default_rng(rngs["env_seed"])
            core = run_episode(env, parts.likelihood, parts.make_filter(rngs["fusion"]), core_policy,
                               parts.termination, cls, start, rngs["policy"])
            assert g.true_class == parts.class_names[cls]
            assert len(g.steps) == core.n_views >= 2, (seed, core.n_views)
            np.testing.assert_allclose(np.array(g.moves).reshape(-1, 2), core.actions, atol=1e-6)
            reached = np.array([s.true_pose for s in g.steps])
            core_reached = np.array([s.true_pose for s in core.steps])
            assert np.all(np.abs(space.difference(reached, core_reached)) < 1e-6)
            assert [s.top_class for s in g.steps] == [parts.class_names[s.top_class] for s in core.steps]
            np.testing.assert_allclose([s.certainty for s in g.steps], [s.certainty for s in core.steps], atol=1e-9)
            assert g.decision.class_name == parts.class_names[core.final.top_class]
            assert g.decision.reason == core.reason and g.decision.views == core.n_views
            # the executed moves the planner records (from the camera poses) are the core's
            recorded = GraphEpisode(g.episode, g.seed, g.mode, g.true_class, g.start_pose)
            for s in g.steps:
                recorded.add(s)
            executed = np.array([s.executed_move for s in recorded.steps[1:]])
            assert np.all(np.abs(executed - space.difference(core_reached[1:], core_reached[:-1])) < 1e-6)
            left = _left_band(space, list(core_reached[:-1]), list(core.actions))
            assert [s.left_band for s in recorded.steps[1:]] == left
            assert all(space.contains(s.true_pose) for s in g.steps)  # band-leaving moves: the reflected pose
            n_left += sum(left)
    finally:
        env.close()
    assert n_left >= 1, f"no move of {scenario}/{policy} with seeds {seeds} left the band: choose other seeds"
