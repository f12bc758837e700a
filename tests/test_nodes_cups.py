"""The graph on the cups scenario (small model, tmp cache): the pybullet simulator as the environment,
the scenario pipeline's model, likelihood, trained kernel-Q policy and termination in the nodes."""
from __future__ import annotations

import numpy as np
import pytest
from test_nodes_harness import EnvironmentSimulator, spinning

from avr_nodes.nodes import components
from avr_nodes.nodes.planner import PlannerNode, make_graph_nodes

pytestmark = [pytest.mark.ros, pytest.mark.sim]


@pytest.fixture(scope="module")
def cups(tmp_path_factory):
    pytest.importorskip("pybullet")
    from avr_nodes.core.scenario import Pipeline, Scenario

    scenario = Scenario.load("cups").replace(model_azimuth_step_deg=5.0, n_particles=360, n_train_episodes=2,
                                             n_noisy=4)
    pipe = Pipeline(scenario, cache_dir=tmp_path_factory.mktemp("cache"), progress=False)
    parts = components.from_pipeline(pipe)
    env = pipe.make_environment("sim", seed=0)
    yield pipe, parts, env
    env.close()
    pipe.close()


def _graph(parts, env, ctx, policy="rl"):
    nodes = make_graph_nodes(parts, ctx, policy, simulator_factory=lambda **kw: EnvironmentSimulator(env, **kw))
    return nodes, PlannerNode(parts, context=ctx)


def test_full_cups_episodes_reach_the_true_class(cups, ros_context):
    """Fixed seeds (2, 4, 6); the small test model (5-degree views, 360 particles, N_R = 2) errs on some others."""
    _, parts, env = cups
    nodes, planner = _graph(parts, env, ros_context)
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph()
        results = [planner.run_episode(i, seed) for i, seed in enumerate((2, 4, 6))]
    for res in results:
        assert res.decision.class_name == res.true_class, res.decision
        assert res.decision.reason == "certainty" and res.decision.certainty >= 0.9
        assert res.steps[-1].pose_error is not None


def test_cups_graph_matches_the_core_episode_runner(cups, ros_context):
    from avr_nodes.core.episode import run_episode

    _, parts, env = cups
    nodes, planner = _graph(parts, env, ros_context)
    seeds = (1, 5)
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph()
        graph = [planner.run_episode(i, seed) for i, seed in enumerate(seeds)]
    policy = parts.make_policy("rl")
    for i, (seed, g) in enumerate(zip(seeds, graph)):
        cls, start = parts.episode_start(seed, i)
        rngs = parts.episode_rngs(seed)
        env.rng = np.random.default_rng(rngs["env_seed"])
        core = run_episode(env, parts.likelihood, parts.make_filter(rngs["fusion"]), policy, parts.termination,
                           cls, start, rngs["policy"])
        assert len(g.steps) == core.n_views
        np.testing.assert_allclose(np.array(g.moves).reshape(-1, 1), core.actions, atol=1e-6)
        assert g.decision.class_name == parts.class_names[core.final.top_class]
        assert g.decision.reason == core.reason
        assert abs(g.decision.certainty - core.final.certainty) < 1e-9
