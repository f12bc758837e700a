"""Bring-up of the whole graph in one process: every node but the planner, sharing one ``Components``.

The simulator (avr_sim's node, or a stand-in from ``simulator_factory``), feature_extractor,
belief_fusion, viewpoint_policy and termination, each its own rclpy Node on the caller's context; the
caller adds them (and the planner) to an executor.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from rclpy.context import Context
from rclpy.node import Node

from .. import components


class SimulatorFactory(Protocol):
    """Makes a node that stands in for avr_sim's simulator (tests: a synthetic renderer)."""

    def __call__(self, *, context: Context) -> Node: ...


def make_graph_nodes(parts: components.Components, context: Context, policy: str | None = "rl",
                     with_simulator: bool = True, simulator_factory: SimulatorFactory | None = None,
                     scenario: str | None = None) -> list[Node]:
    """Every node of the graph except the planner, on ``context`` (the simulator first).

    ``policy`` None leaves the viewpoint_policy node's parameter to the parameter file (default rl);
    ``scenario`` sets every node's ``scenario`` parameter (they share ``parts``).
    """
    from rclpy.parameter import Parameter

    from ..belief_fusion import BeliefFusionNode
    from ..feature_extractor import FeatureExtractorNode
    from ..termination import TerminationNode
    from ..viewpoint_policy import ViewpointPolicyNode

    common = [] if scenario is None else [Parameter("scenario", value=scenario)]
    nodes: list[Node] = []
    try:
        if with_simulator:
            if simulator_factory is None:
                from avr_sim.sim_node import SimulatorNode

                # the scenario's settings win over a parameter file's (whose keys are the scenario's, not the node's)
                sim_params = [Parameter(k, value=v) for k, v in parts.simulator_settings.items()]
                nodes.append(SimulatorNode(context=context, parameter_overrides=sim_params))
            else:
                nodes.append(simulator_factory(context=context))
        nodes.append(FeatureExtractorNode(parts, context=context, parameter_overrides=list(common)))
        nodes.append(BeliefFusionNode(parts, context=context, parameter_overrides=list(common)))
        chosen = [] if policy is None else [Parameter("policy", value=policy)]
        nodes.append(ViewpointPolicyNode(parts, context=context, parameter_overrides=common + chosen))
        nodes.append(TerminationNode(parts, context=context, parameter_overrides=list(common)))
    except BaseException:
        for n in nodes:
            n.destroy_node()
        raise
    return nodes


def effective_policy(nodes: Sequence[Node], mode: str) -> str:
    """The policy the graph's viewpoint-policy node runs (``random`` in train mode), or ``external`` when it
    runs in another process (``--coordinator-only``)."""
    if mode == "train":
        return "random"
    from ..viewpoint_policy import ViewpointPolicyNode

    for n in nodes:
        if isinstance(n, ViewpointPolicyNode):
            return str(n.params["policy"])
    return "external"
