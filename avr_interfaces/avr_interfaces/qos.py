"""QoS profiles of the avr graph.

``LOCKSTEP``: reliable, keep-last, volatile. The recognition loop is lock-step (one message per step
and topic, the next step only after the previous answer), so a small depth never drops a message;
reliability makes a lost sample a protocol error rather than a silent gap.

``LATCHED``: reliable, transient local, keep-last 1: a late subscriber (RViz, a recorder, a node in
another process) receives the last value at once (class probabilities, the final decision, sim status).

Subscribers must use the same profile as the publisher of the topic (``avr_interfaces.topics`` names
it per topic): a volatile subscriber on a transient-local topic works but misses the latched value.

Transport: :func:`use_transport_defaults` (called by every avr process before ``rclpy.init``) points Fast DDS
at ``fastdds_profiles.xml`` unless the user chose a profiles file: reliable writers send their heartbeat
every 20 ms instead of every 3 s, so an acknowledgement across processes (the planner's episode start)
takes milliseconds (measured: two-process step 1470 -> 41 ms, docs/graph.md "Performance").
"""
from __future__ import annotations

import os
from collections.abc import MutableMapping
from pathlib import Path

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


#: Fast DDS reads its XML profiles from this variable (Fast DDS 2.x, the one ROS 2 Jazzy ships)
FASTDDS_PROFILES_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"
#: the profiles file shipped with avr_interfaces
FASTDDS_PROFILES = Path(__file__).with_name("fastdds_profiles.xml")


def use_transport_defaults(environ: MutableMapping[str, str] = os.environ) -> None:
    """Use avr's Fast DDS profiles (fast heartbeats) unless a profiles file is set already; call before
    ``rclpy.init`` (the middleware reads it when it creates the process's participant)."""
    if FASTDDS_PROFILES.is_file():
        environ.setdefault(FASTDDS_PROFILES_VARIABLE, str(FASTDDS_PROFILES))
