"""QoS profiles shared by the planner's nodes and their listeners (tests, benches, recorders)."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["EVENTS_QOS"]

#: ``pick_events`` and ``conveyor_sim/outcomes``: reliable, the last 10 000 kept for late joiners
#: (transient local): a monitor or recorder that starts, or is discovered, after the first
#: objects still gets their events (a volatile topic lost the first seconds of every run).
#: Subscribe with the same profile to receive that history.
EVENTS_QOS = QoSProfile(
    depth=10000,
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
