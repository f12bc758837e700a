"""Scenario consistency on the synthetic graph: nodes that run other settings are refused by the planner, and
refuse an episode start whose fingerprint is not theirs; they never contribute to a decision."""
from __future__ import annotations

import time

import pytest
from rclpy.parameter import Parameter

from avr_interfaces import conversions as cv
from avr_interfaces import topics
from avr_nodes.nodes.planner import PlannerNode, StepError, make_graph_nodes, run
from avr_nodes.nodes.termination import TerminationNode
from support.nodes_harness import FakeSimulator, spinning, synthetic_components
from support.reliability_harness import Probe, belief_cloud, bench, header, uniform_belief

pytestmark = pytest.mark.ros

START = 1_000_000_000


def _planner(parts, ctx):
    return PlannerNode(parts, context=ctx, parameter_overrides=[Parameter("step_timeout", value=10.0)])


def _graph_with(ctx, parts, role, other):
    """The synthetic graph with the node of ``role`` built from ``other`` components."""
    nodes = make_graph_nodes(parts, ctx, "random", simulator_factory=FakeSimulator)
    i = next(k for k, n in enumerate(nodes) if n.get_name() == role)
    kind = type(nodes[i])
    nodes[i].destroy_node()
    extra = [Parameter("policy", value="random")] if role == "viewpoint_policy" else []
    nodes[i] = kind(other, context=ctx, parameter_overrides=extra)
    return nodes


def test_every_node_announces_what_it_runs_with(ros_context):
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=FakeSimulator)
    planner = _planner(parts, ros_context)
    with spinning(ros_context, [*nodes, planner]):
        planner.wait_for_graph()  # matched, announced and alike: no error
        infos = {i.role: i for i in planner.graph_check.present()}
    assert set(infos) == {"feature_extractor", "belief_fusion", "viewpoint_policy", "termination"}
    assert infos["termination"].settings["t_max"] == 5 and infos["termination"].settings["certainty_threshold"] == 0.9
    assert infos["viewpoint_policy"].parameters == {"policy": "random"}
    assert all(i.fingerprint == planner.graph_check.fingerprints[r] for r, i in infos.items())
    assert infos["termination"].settings["classes"] == list(parts.class_names)


@pytest.mark.parametrize(("role", "other", "named"), [
    ("termination", dict(t_max=4), "t_max: ours 5 / theirs 4"),
    ("belief_fusion", dict(n_particles=200), "classes"),  # hand-made components: the particles are not announced
])
def test_the_planner_refuses_a_node_with_other_settings(ros_context, role, other, named):
    parts = synthetic_components()
    odd = synthetic_components(**other)
    if role == "belief_fusion":  # another class order: what a node of another scenario would have
        odd.class_names = tuple(reversed(odd.class_names))
    nodes = _graph_with(ros_context, parts, role, odd)
    planner = _planner(parts, ros_context)
    probe = Probe(ros_context, watched=(topics.DECISION, topics.EPISODE, topics.SIM_RESET))
    with spinning(ros_context, [*nodes, planner, probe.node]):
        with pytest.raises(StepError) as refused:
            run(planner, 2, 0, "recognize", None, printer=lambda _: None)
        with pytest.raises(StepError, match="no episode started"):
            planner.run_episode(0, 0)  # not even when asked directly
    text = str(refused.value)
    assert f"\n  {role}: {named}" in text, text
    assert text.splitlines()[-1].startswith(f"fix: restart {role} on the planner's scenario 'cups': "
                                            f"`ros2 run avr_nodes {role} --ros-args --params-file "), text
    assert not probe.got[topics.EPISODE.name] and not probe.got[topics.SIM_RESET.name]
    assert not probe.got[topics.DECISION.name]


def test_a_node_refuses_an_episode_start_with_another_fingerprint_and_never_contributes(ros_context):
    parts = synthetic_components()
    node = TerminationNode(synthetic_components(t_max=4), context=ros_context)
    expected = {"termination": "0123456789abcdef"}  # what a planner of another scenario expects
    cloud = belief_cloud(uniform_belief(parts.class_names, parts.space), START)
    with bench(ros_context, node, (topics.EPISODE, topics.BELIEF), (topics.ERRORS,)) as b:
        p = b.probe
        p.publish(topics.EPISODE, cv.EpisodeStart(0, 1, "recognize", header(START), "figures", expected).to_msg())
        assert b.spin_until(lambda: p.error_for(START) is not None)
        p.publish(topics.BELIEF, cloud)
        assert b.spin_until(lambda: node.dropped["before_episode"] >= 1)
        assert not p.got[topics.TERMINATION.name] and not p.got[topics.POSE_ESTIMATE.name]
        # its own fingerprint (or none: an older planner's start) is accepted
        own = {"termination": node.node_info.fingerprint}
        p.publish(topics.EPISODE, cv.EpisodeStart(1, 1, "recognize", header(START + 10), "cups", own).to_msg())
        p.publish(topics.BELIEF, belief_cloud(uniform_belief(parts.class_names, parts.space), START + 10))
        assert b.spin_until(lambda: START + 10 in p.stamps(topics.TERMINATION))
    err = p.error_for(START)
    assert err.node == "termination" and err.message.startswith("refusing episode 0")
    assert "scenario 'figures'" in err.message and "0123456789abcdef" in err.message
    assert node.node_info.fingerprint in err.message and "--params-file" in err.message
    assert node.dropped["refused_episode"] == 1


def test_a_feature_extractor_drops_the_images_of_a_refused_episode(ros_context):
    import numpy as np

    from avr_nodes.nodes.feature_extractor import FeatureExtractorNode
    from support.nodes_harness import CLASSES, render

    node = FeatureExtractorNode(synthetic_components(), context=ros_context)
    with bench(ros_context, node, (topics.EPISODE, topics.IMAGE), (topics.ERRORS,)) as b:
        p = b.probe
        p.publish(topics.EPISODE, cv.EpisodeStart(0, 1, "recognize", header(START), "other",
                                                  {"feature_extractor": "f" * 16}).to_msg())
        assert b.spin_until(lambda: p.error_for(START) is not None)
        p.publish(topics.IMAGE, cv.image_to_msg(render(CLASSES[0], np.array([0.0])), header(START)))
        assert b.spin_until(lambda: node.dropped["refused_episode"] >= 2)  # the episode start and its image
        assert not p.got[topics.FEATURES.name]


def test_a_node_that_joins_with_other_settings_is_refused_before_the_next_episode(ros_context):
    """The graph runs an episode; a second termination node of other settings appears: the next episode is
    refused (no episode start, no decision) instead of letting its verdicts in."""
    parts = synthetic_components()
    nodes = make_graph_nodes(parts, ros_context, "random", simulator_factory=FakeSimulator)
    planner = _planner(parts, ros_context)
    probe = Probe(ros_context, watched=(topics.DECISION, topics.EPISODE))
    with spinning(ros_context, [*nodes, planner, probe.node]) as ex:
        planner.wait_for_graph()
        assert planner.run_episode(0, 0).decision is not None
        late = TerminationNode(synthetic_components(t_max=3), context=ros_context)  # same name, other settings
        ex.add_node(late)
        deadline = time.monotonic() + 10
        while len(planner.graph_check.present()) < 5 and time.monotonic() < deadline:
            time.sleep(0.05)
        episodes_before = len(probe.got[topics.EPISODE.name])
        decisions_before = len(probe.got[topics.DECISION.name])
        with pytest.raises(StepError, match=r"\n  termination is announced on 'avr/node_info' with 2 different "
                                            r"settings, a conflict .*: t_max: ours 5 / theirs 3"):  # one name, two
            planner.run_episode(1, 1)
        assert len(probe.got[topics.EPISODE.name]) == episodes_before
        assert len(probe.got[topics.DECISION.name]) == decisions_before
        ex.remove_node(late)
        late.destroy_node()
