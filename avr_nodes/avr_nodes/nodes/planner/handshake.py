"""The planner's start-up handshake: its peers by node name, their subscriptions matched, no second planner.

Endpoint counts cannot tell a peer from the planner's own bag recorder (or a viewer, a probe), so the planner
knows its peers by the node names they announce on ``avr/node_info`` (``GraphCheck``) and waits until, on
every topic it publishes requests on, a subscription of each peer role is in the graph *and* the planner's
publisher has matched every compatible subscription the graph lists (so the episode start and the reset, sent
with volatile QoS, reach every peer). Another node publishing ``avr/episode`` on the same topic is a second
planner: refused, naming it.
"""
from __future__ import annotations

import os
from collections.abc import Sequence

from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.topic_endpoint_info import TopicEndpointInfo

from avr_interfaces import topics

from ..consistency import SIMULATOR, GraphCheck

#: per topic the planner publishes requests on: the roles whose nodes must be subscribed before an episode
PEERS: tuple[tuple[topics.Topic, tuple[str, ...]], ...] = (
    (topics.SIM_RESET, (SIMULATOR,)),
    (topics.MOVE, (SIMULATOR, "belief_fusion", "termination")),
    (topics.EPISODE, ("feature_extractor", "belief_fusion", "viewpoint_policy", "termination")),
)


def _full(node_name: str, namespace: str) -> str:
    return f"{namespace.rstrip('/')}/{node_name}"


def other_planners(node: Node, pub_episode: Publisher) -> list[str]:
    """The nodes other than ``node`` that publish the planner's ``avr/episode`` (one of the same name is named
    too: ``node`` has one publisher there, so a second one of its name is another node's)."""
    me = _full(node.get_name(), node.get_namespace())
    names = [_full(i.node_name, i.node_namespace) for i in node.get_publishers_info_by_topic(pub_episode.topic_name)]
    # an endpoint whose node is not (or no longer) known (a leftover of a process that ended) is no planner
    others = [n for n in names if n != me and "_NODE_NAME_UNKNOWN_" not in n]
    if names.count(me) > 1:
        others.append(f"{me} (another node of this planner's name)")
    return sorted(set(others))


def second_planner_error(node: Node, pub_episode: Publisher) -> str | None:
    """The refusal when another planner publishes on this planner's ``avr/episode``, else None."""
    others = other_planners(node, pub_episode)
    if not others:
        return None
    return (f"another planner runs on ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}: {', '.join(others)} "
            f"publishes '{pub_episode.topic_name}' too; two planners would reset each other's episodes. Stop it "
            f"(or run this graph on another ROS_DOMAIN_ID or namespace); no episode started")


def _compatible(pub: Publisher, info: TopicEndpointInfo) -> bool:
    """Whether ``pub`` can match the subscription ``info`` (the request-offered rules of reliability and
    durability; rclpy's ``qos_check_compatible`` takes the graph's "infinite" deadline for one the publisher lacks)."""
    offered, wanted = pub.qos_profile, info.qos_profile
    if wanted.reliability == ReliabilityPolicy.RELIABLE and offered.reliability == ReliabilityPolicy.BEST_EFFORT:
        return False
    return not (wanted.durability == DurabilityPolicy.TRANSIENT_LOCAL
                and offered.durability == DurabilityPolicy.VOLATILE)


def unmatched(node: Node, graph: GraphCheck, publishers: dict[str, Publisher], own: Sequence[str] = ()) -> list[str]:
    """What keeps the handshake open, one line each (empty: every peer is subscribed and matched).

    ``publishers``: topic name -> the planner's publisher on it; ``own``: node names of the planner's own
    helpers (its recorder) that are never peers. A role without any announcement (a stand-in simulator that
    announces nothing, when the planner compares no simulator settings) is satisfied by any subscriber that is
    not one of ``own``.
    """
    alive = node.get_node_names()
    by_role: dict[str, set[str]] = {}
    for info in graph.present(alive):
        by_role.setdefault(info.role, set()).add(info.node)
    announcing = set(graph.expected) | ({SIMULATOR} if graph.simulator else set())
    out = []
    for topic, roles in PEERS:
        pub = publishers[topic.name]
        subs = [i for i in node.get_subscriptions_info_by_topic(pub.topic_name) if _compatible(pub, i)]
        names = {i.node_name for i in subs}
        for role in roles:
            peers = by_role.get(role)
            if peers is None:
                if role not in announcing and names - set(own) - {node.get_name()}:
                    continue  # announces nothing, compared with nothing: any subscriber will do
                out.append(f"no {role} node is subscribed to '{topic.name}'" if role not in announcing
                           else f"{role} has not announced itself on '{topics.NODE_INFO.name}'")
            elif not peers & names:
                out.append(f"{role} ({', '.join(sorted(peers))}) is not subscribed to '{topic.name}' yet")
        matched = pub.get_subscription_count()
        if matched < len(subs):
            out.append(f"'{topic.name}': {matched} of the {len(subs)} subscriptions in the graph matched "
                       f"({', '.join(sorted(names))})")
    return out
