"""The node graph in one process (own context per test) on a synthetic scenario and a stand-in simulator."""
from __future__ import annotations

import numpy as np
import pytest
from rclpy.parameter import Parameter

from avr_nodes.nodes.planner import PlannerNode, StepError, make_graph_nodes, run
from support.nodes_harness import FakeSimulator, spinning, synthetic_components

pytestmark = pytest.mark.ros


def _planner(parts, ctx, **params):
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    return PlannerNode(parts, context=ctx, parameter_overrides=overrides)


def test_an_episode_runs_lock_step_and_decides(ros_context, tmp_path):
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=FakeSimulator)
    planner = _planner(parts, ros_context, step_timeout=5.0)
    lines: list[str] = []
    with spinning(ros_context, [*nodes, planner]):
        results = run(planner, 2, 3, "evaluate", tmp_path, printer=lines.append)
    for res in results:
        assert res.decision is not None and 1 <= res.decision.views <= 5
        assert [s.t for s in res.steps] == list(range(1, len(res.steps) + 1))
        assert len(res.moves) == len(res.steps) - 1
        assert all(s.true_pose is not None and s.pose_error is not None for s in res.steps)
        assert (tmp_path / f"episode_{res.episode:03d}.png").stat().st_size > 1000
    text = "\n".join(lines)
    assert "decision:" in text and "summary: 2 episodes" in text


def test_a_missing_node_is_named_in_the_timeout(ros_context):
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=FakeSimulator)
    extractor = next(n for n in nodes if n.get_name() == "feature_extractor")
    nodes.remove(extractor)
    extractor.destroy_node()
    # the image must arrive within the timeout for the missing features to be named: 5 s bounds the wait under load
    planner = _planner(parts, ros_context, step_timeout=5.0)
    with spinning(ros_context, [*nodes, planner]):
        with pytest.raises(StepError, match="feature_extractor"):
            planner.wait_for_graph(timeout=0.5)
        with pytest.raises(StepError, match=r"no message on 'avr/features'.*feature_extractor"):
            planner.run_episode(0, 1)


@pytest.mark.parametrize("policy", ["random", "info_gain"])
def test_graph_reproduces_the_core_episode_runner(ros_context, policy):
    """Same seed: the graph commands the same moves and reaches the same decision as core run_episode."""
    from avr_nodes.core.episode import run_episode
    from support.nodes_harness import make_environment

    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, policy, simulator_factory=FakeSimulator)
    planner = _planner(parts, ros_context, step_timeout=10.0)
    seeds = (11, 12)
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph()
        graph = [planner.run_episode(i, s) for i, s in enumerate(seeds)]
    for i, (seed, g) in enumerate(zip(seeds, graph)):
        cls, start = parts.episode_start(seed, i)
        rngs = parts.episode_rngs(seed)
        core = run_episode(make_environment(rngs["env_seed"]), parts.likelihood, parts.make_filter(rngs["fusion"]),
                           parts.make_policy(policy), parts.termination, cls, start, rngs["policy"])
        assert g.true_class == parts.class_names[core.class_index]
        assert len(g.steps) == core.n_views >= 2
        np.testing.assert_allclose(np.array(g.moves).reshape(-1, 1), core.actions, atol=1e-9)
        assert g.decision.class_name == parts.class_names[core.final.top_class]
        assert g.decision.reason == core.reason
        assert abs(g.decision.certainty - core.final.certainty) < 1e-9
        for gs, cs in zip(g.steps, core.steps):
            np.testing.assert_allclose(gs.true_pose, cs.true_pose, atol=1e-9)
            np.testing.assert_allclose(gs.probabilities, cs.class_probabilities, atol=1e-9)


def test_train_mode_writes_an_experience_base_that_recognize_mode_loads(ros_context_factory, tmp_path):
    from avr_nodes.core.experience import ExperienceBase

    path = tmp_path / "experience.npz"
    parts = synthetic_components(t_max=4, experience_path=path)
    ctx = ros_context_factory()
    nodes = make_graph_nodes(parts, ctx, "random", simulator_factory=FakeSimulator)
    planner = _planner(parts, ctx, step_timeout=10.0)
    lines: list[str] = []
    with spinning(ctx, [*nodes, planner]):
        train = run(planner, 3, 0, "train", None, printer=lines.append)
    assert all(len(r.steps) == 4 for r in train)  # training runs to T_max
    assert any(str(path) in line for line in lines if line.startswith("experience base written"))
    base = ExperienceBase.load(path)
    assert base.size == 3 * 3 and np.all(np.isfinite(base.q))
    np.testing.assert_allclose(base.actions, np.concatenate([np.array(r.moves) for r in train]))

    # a fresh graph (new context) in recognize mode with the learned policy loads that file
    ctx2 = ros_context_factory()
    parts2 = synthetic_components(t_max=4, experience_path=path)
    nodes2 = make_graph_nodes(parts2, ctx2, "rl", simulator_factory=FakeSimulator)
    policy_node = next(n for n in nodes2 if n.get_name() == "viewpoint_policy")
    assert type(policy_node.policy("rl")).__name__ == "KernelQPolicy"
    assert policy_node.policy("rl").experience.size == base.size
    planner2 = _planner(parts2, ctx2, step_timeout=20.0)
    with spinning(ctx2, [*nodes2, planner2]):
        res = run(planner2, 1, 5, "recognize", None, printer=lambda _: None)
    assert res[0].decision is not None and res[0].decision.views >= 1


def test_rl_without_experience_fails_at_start_up_naming_the_problem(ros_context, tmp_path):
    from avr_nodes.nodes.viewpoint_policy import ViewpointPolicyNode

    parts = synthetic_components(experience_path=tmp_path / "missing.npz")
    with pytest.raises(ValueError, match="needs an experience base"):
        ViewpointPolicyNode(parts, context=ros_context)


def test_parameters_are_validated_with_the_allowed_range(ros_context):
    from avr_nodes.nodes.common import ParameterError

    parts = synthetic_components()
    with pytest.raises(ParameterError, match=r"'step_timeout'.*must be in \[0.1, 3600.0\]"):
        _planner(parts, ros_context, step_timeout=0.0)
    with pytest.raises(ParameterError, match=r"'mode'.*'recognize', 'train'"):
        _planner(parts, ros_context, mode="play")
    with pytest.raises(ParameterError, match=r"'episodes' is invalid.*INTEGER.*must be in \[1, 100000\]"):
        _planner(parts, ros_context, episodes="many")


def test_a_node_error_stops_the_step_at_once_with_its_message(ros_context):
    """An image the model cannot use: feature_extractor reports on avr/errors and the planner stops with it."""
    from avr_nodes.core.episode import RenderEnvironment
    from support.nodes_harness import CLASSES, SPACE, EnvironmentSimulator

    parts = synthetic_components()
    wrong_size = RenderEnvironment(lambda name, pose: np.zeros((9, 9), dtype=np.uint8), CLASSES, SPACE)
    nodes = make_graph_nodes(parts, ros_context, "random",
                             simulator_factory=lambda **kw: EnvironmentSimulator(wrong_size, **kw))
    planner = _planner(parts, ros_context, step_timeout=60.0)
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph()
        with pytest.raises(StepError, match=r"view 1 .*feature_extractor: cannot extract features"):
            planner.run_episode(0, 0)


def test_a_refused_reset_stops_the_episode_with_the_simulator_message(ros_context):
    from avr_nodes.core.episode import RenderEnvironment
    from support.nodes_harness import SPACE, EnvironmentSimulator, render

    parts = synthetic_components()
    other_objects = RenderEnvironment(render, ("x", "y", "z"), SPACE)
    nodes = make_graph_nodes(parts, ros_context, "random",
                             simulator_factory=lambda **kw: EnvironmentSimulator(other_objects, **kw))
    planner = _planner(parts, ros_context, step_timeout=60.0)
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph()
        with pytest.raises(StepError, match=r"simulator: unknown object 'stripes_a'"):
            planner.run_episode(0, 0)


def test_plot_of_a_two_dimensional_belief(tmp_path):
    from avr_nodes.core.types import Belief, PoseSpace
    from avr_nodes.nodes.planner import GraphEpisode, GraphStep, plot_episode

    rng = np.random.default_rng(0)
    space = PoseSpace(dims=2)
    steps = []
    for t in (1, 2):
        poses = np.column_stack([rng.uniform(0, 360, 200), rng.uniform(10, 80, 200)])
        w = rng.uniform(size=200)
        b = Belief(("a", "b"), rng.integers(0, 2, 200), poses, w / w.sum(), space)
        steps.append(GraphStep(t, None if t == 1 else np.array([10.0, 5.0]), "a", 0.6, b.class_probabilities(), b,
                                np.array([30.0, 40.0]), np.array([31.0, 42.0]), 2.2, t))
    res = GraphEpisode(0, 0, "recognize", "a", np.array([30.0, 40.0]), steps)
    png = plot_episode(res, tmp_path / "p.png", ("a", "b"))
    assert png.stat().st_size > 1000


def test_the_episode_plot_shows_the_camera_images_beside_the_belief(tmp_path):
    """The images the feature extractor saw (avr/image, kept serialized by the planner) are decoded into the steps
    and drawn: a pure red test image appears in the PNG, a view without one says so; a bad message is no image."""
    from matplotlib.image import imread
    from rclpy.serialization import serialize_message

    from avr_interfaces import conversions as cv
    from avr_nodes.core.types import Belief, PoseSpace
    from avr_nodes.nodes.planner import GraphEpisode, GraphStep, plot_episode
    from avr_nodes.nodes.planner.records import captured_image

    red = np.zeros((48, 48, 3), np.uint8)
    red[..., 0] = 255
    raw = serialize_message(cv.image_to_msg(red, cv.make_header(7)))
    assert np.array_equal(captured_image(raw), red)
    assert captured_image(b"not an image") is None and captured_image(None) is None
    rng = np.random.default_rng(0)
    space = PoseSpace(dims=1)
    names = tuple(f"c{i}" for i in range(10))
    steps = []
    for t, image in ((1, captured_image(raw)), (2, None)):
        w = rng.uniform(size=100)
        b = Belief(names, rng.integers(0, 10, 100), rng.uniform(0, 360, (100, 1)), w / w.sum(), space)
        steps.append(GraphStep(t, None, "c0", 0.5, b.class_probabilities(), b, None, None, None, t, image=image))
    res = GraphEpisode(0, 0, "recognize", None, np.array([0.0]), steps)
    pixels = imread(plot_episode(res, tmp_path / "with.png", names, 0.9))[..., :3]
    is_red = (pixels[..., 0] > 0.99) & (pixels[..., 1] < 0.01) & (pixels[..., 2] < 0.01)
    assert is_red.sum() > 400, is_red.sum()  # the image, scaled into its panel (no line of the belief is pure red)
    res.drop_images()
    assert all(s.image is None for s in res.steps)
    pixels = imread(plot_episode(res, tmp_path / "without.png", names, 0.9))[..., :3]
    assert not ((pixels[..., 0] > 0.99) & (pixels[..., 1] < 0.01) & (pixels[..., 2] < 0.01)).any()


def test_float32_wire_runs_an_episode(ros_context):
    """wire_precision float32 (the compact form of the contract) still gives a complete, valid episode."""
    from avr_nodes.nodes.belief_fusion import BeliefFusionNode
    from avr_nodes.nodes.feature_extractor import FeatureExtractorNode
    from avr_nodes.nodes.termination import TerminationNode
    from avr_nodes.nodes.viewpoint_policy import ViewpointPolicyNode

    parts = synthetic_components()
    f32 = [Parameter("wire_precision", value="float32")]
    nodes = [FakeSimulator(context=ros_context), FeatureExtractorNode(parts, context=ros_context, parameter_overrides=f32),
             BeliefFusionNode(parts, context=ros_context, parameter_overrides=f32),
             ViewpointPolicyNode(parts, context=ros_context, parameter_overrides=[Parameter("policy", value="random")]),
             TerminationNode(parts, context=ros_context)]
    planner = _planner(parts, ros_context, step_timeout=10.0)
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph()
        res = planner.run_episode(0, 4)
    assert res.decision is not None and res.decision.views == len(res.steps) >= 1
    assert all(abs(float(s.probabilities.sum()) - 1.0) < 1e-9 for s in res.steps)
    # every view's camera image reached the planner for the episode's plot (avr/image, no topic of its own)
    assert all(s.image is not None and s.image.dtype == np.uint8 and s.image.ndim in (2, 3) for s in res.steps)
    assert sum(planner.dropped.values()) == sum(planner.dropped[k] for k in ("stale",))  # nothing refused
