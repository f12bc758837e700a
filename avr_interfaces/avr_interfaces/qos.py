"""QoS profiles of the avr graph.

``LOCKSTEP``: reliable, keep-last, volatile. The recognition loop is lock-step (one message per step
and topic, the next step only after the previous answer), so a small depth never drops a message;
reliability makes a lost sample a protocol error rather than a silent gap.

``LATCHED``: reliable, transient local, keep-last 1: a late subscriber (RViz, a recorder, a node in
another process) receives the last value at once (class probabilities, the final decision, sim status).

Subscribers must use the same profile as the publisher of the topic (``avr_interfaces.topics`` names
it per topic): a volatile subscriber on a transient-local topic works but misses the latched value.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LOCKSTEP_DEPTH = 10

LOCKSTEP = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=LOCKSTEP_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

PROFILES: dict[str, QoSProfile] = {"lockstep": LOCKSTEP, "latched": LATCHED}


def profile(name: str) -> QoSProfile:
    """The profile called ``name`` ('lockstep' or 'latched')."""
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown QoS profile '{name}': use one of {sorted(PROFILES)}") from None
