"""What the planner's timeouts and refusals say about their cause (floods, wrong causes: docs/reliability.md, round three).

- **A flood.** The lock-step topics are keep-last with a small depth
  (``avr_interfaces.qos.LOCKSTEP_DEPTH``) and their messages keyless standard ones, so a reader
  lagging behind a flood of foreign messages (valid-looking, other stamps) loses the oldest, and
  the step's own answer can be among them. The producer that did answer is not the cause: the
  timeout names each flooded topic, how many foreign messages came on it during the step and its
  publishers (:func:`flood_note`, :func:`flood_timeout`).
- **Who is there.** A silent topic's timeout says whether anyone publishes it now (a producer that
  is gone and one that is there but stuck are different faults, :func:`publishers_now`); an
  episode start nobody acknowledged names every subscriber, the graph's and the others, instead of
  three nodes that may be fine (:func:`subscribers_now`); an error report for the step on a topic
  that nodes outside the graph publish too says it may be forged (:func:`forged_note`).
"""
from __future__ import annotations

from collections.abc import Collection, Mapping

from rclpy.node import Node

from avr_interfaces.qos import LOCKSTEP_DEPTH

from ..common import clip

#: node names listed at most per topic
MAX_NAMED = 4


def _names(names: Collection[str]) -> str:
    shown = sorted(names)
    more = ", ..." if len(shown) > MAX_NAMED else ""
    return ", ".join(clip(n, 40) for n in shown[:MAX_NAMED]) + more


def flooded(foreign: Mapping[str, int], least: int = LOCKSTEP_DEPTH) -> dict[str, int]:
    """The topics of ``foreign`` (topic -> messages of other stamps during a step) with at least
    ``least``: as many as a keep-last reader holds, enough to push the step's own message out of
    it; most first."""
    big = ((n, k) for n, k in foreign.items() if k >= least)
    return dict(sorted(big, key=lambda nk: (-nk[1], nk[0])))


def flood_note(node: Node, foreign: Mapping[str, int], producers: Mapping[str, str]) -> str:
    """One clause per flooded topic: its foreign messages and its publishers (the graph's
    ``producers`` named as such); empty when no topic was flooded."""
    out = []
    for name, count in flooded(foreign).items():
        pubs = [i.node_name for i in node.get_publishers_info_by_topic(name)]
        own = producers.get(name)
        others = [p for p in pubs if p != own]
        mine = f"the graph's {own} and " if own in pubs else ""
        listed = f": {_names(others)}" if others else ""
        out.append(f"'{name}' got {count} messages of other steps from {len(pubs)} publisher(s) "
                   f"({mine}{len(others)} other(s){listed})")
    return "; ".join(out)


def flood_timeout(head: str, note: str, producer: str, domain: str) -> str:
    """The timeout's message when ``note`` (:func:`flood_note`) names a flood: the flood, not
    ``producer``."""
    return (f"{head}, and the graph's topics were flooded during this step: {note}. A flood of "
            f"foreign messages pushes the step's own answer out of a reader's keep-last history "
            f"(depth {LOCKSTEP_DEPTH}), so the cause is most likely the flood, not the {producer} "
            f"node: stop the publishers that are not the graph's on ROS_DOMAIN_ID={domain} "
            f"(ros2 topic info -v <topic> lists them)")


def publishers_now(node: Node, name: str) -> str:
    """Who publishes ``name`` now, for a timeout on it: nobody (the producer has gone: crashed,
    killed, another domain), or its publishers (the producer is there but did not answer)."""
    pubs = [i.node_name for i in node.get_publishers_info_by_topic(name)]
    if not pubs:
        return ("nobody publishes it now: the node has gone (crashed, killed) or runs on another "
                "ROS_DOMAIN_ID")
    return (f"{len(pubs)} publisher(s) of it are in the graph ({_names(pubs)}): it is there but "
            f"did not answer this step (stopped, stuck or overloaded, or its input for the step "
            f"was lost)")


def subscribers_now(node: Node, name: str, graph: Collection[str]) -> str:
    """The subscribers of ``name`` now, the nodes of ``graph`` (those that announced themselves)
    and the others: for an episode start nobody acknowledged, where a stopped or foreign reliable
    reader holds everyone up."""
    subs = {i.node_name for i in node.get_subscriptions_info_by_topic(name)}
    ours, others = subs & set(graph), subs - set(graph)
    text = f"its subscribers now: {_names(ours) or 'none of the graph'}"
    if others:
        text += (f", and {len(others)} not of the graph ({_names(others)}): a reliable "
                 f"subscriber that stopped (SIGSTOP) or does not acknowledge holds every episode "
                 f"start up; stop it")
    return text


def forged_note(node: Node, name: str, graph: Collection[str]) -> str:
    """For an error report on ``name`` that ends a step: a note when nodes outside ``graph``
    publish ``name`` too (the report's node field is the sender's word, so it may be forged);
    empty otherwise."""
    others = {i.node_name for i in node.get_publishers_info_by_topic(name)} - set(graph)
    if not others:
        return ""
    return (f" (reported on '{name}', which {len(others)} node(s) outside the graph publish too: "
            f"{_names(others)}; the report may be forged: stop them)")
