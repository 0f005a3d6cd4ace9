"""What the bag tools share on the ROS side: signals that only raise a flag, QoS conversions, and
the rclpy class of a type name."""

from __future__ import annotations

import importlib
import signal
import threading

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

__all__ = ["StopFlag", "qos_from_rclpy", "rclpy_profile", "rclpy_type", "split_ros_args"]


class StopFlag:
    """SIGINT and SIGTERM set a flag that the tool's own loop checks.

    Not ``run_node``'s KeyboardInterrupt: an exception raised wherever the signal lands could
    leave the rosbags writer between two records of a chunk, and the bag corrupt. Install before
    ``rclpy.init(signal_handler_options=SignalHandlerOptions.NO)``.
    """

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signal: str | None = None
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._on_signal)

    def _on_signal(self, signum: int, frame: object) -> None:
        self.signal = self.signal or signal.Signals(signum).name
        self.event.set()

    def __bool__(self) -> bool:
        return self.event.is_set()


def split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """(the tool's own arguments, the argv for ``rclpy.init``): everything from ``--ros-args``
    on is ROS's. Not ``rclpy.utilities.remove_ros_args``: it also takes any ``a:=b`` for a
    (deprecated) ROS remap rule, which is the syntax of ``replay --remap``."""
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        return argv[1:i], [argv[0], *argv[i:]]
    return argv[1:], argv[:1]


def _time(d: object) -> QosTime:
    ns = int(getattr(d, "nanoseconds", 0))
    return QosTime(ns // 10**9, ns % 10**9)


def qos_from_rclpy(profile: QoSProfile) -> Qos:
    """The rosbags ``Qos`` (metadata ``offered_qos_profiles``) of an rclpy profile.

    The policy values are rmw's in both (RELIABLE = 1, TRANSIENT_LOCAL = 1, ...).
    """
    return Qos(
        QosHistory(int(profile.history)),
        int(profile.depth),
        QosReliability(int(profile.reliability)),
        QosDurability(int(profile.durability)),
        _time(profile.deadline),
        _time(profile.lifespan),
        QosLiveliness(int(profile.liveliness)),
        _time(profile.liveliness_lease_duration),
        bool(profile.avoid_ros_namespace_conventions),
    )


#: topics whose publishers are transient local in the stack (``EVENTS_QOS``): played so when a
#: bag has no QoS for them (their subscribers are transient local and would not match)
LATCHED_TOPICS = ("/pick_events", "/conveyor_sim/outcomes", "/conveyor_sim/truth")


def rclpy_profile(offered: list[Qos], topic: str = "", default_depth: int = 100) -> QoSProfile:
    """A publisher profile offering what the recorded publishers offered (the first profile's
    reliability and durability; depth at least ``default_depth``). When nothing was recorded
    (a bag from a recorder that stores no QoS): reliable, and transient local for the
    ``LATCHED_TOPICS`` (depth 10 000), volatile for the others."""
    reliability, durability, depth = ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE, 0
    if not offered and topic in LATCHED_TOPICS:
        durability, depth = DurabilityPolicy.TRANSIENT_LOCAL, 10000
    if offered:
        q = offered[0]
        if q.reliability is QosReliability.BEST_EFFORT:
            reliability = ReliabilityPolicy.BEST_EFFORT
        if q.durability is QosDurability.TRANSIENT_LOCAL:
            durability = DurabilityPolicy.TRANSIENT_LOCAL
        depth = q.depth
    return QoSProfile(
        depth=max(depth, default_depth),
        history=HistoryPolicy.KEEP_LAST,
        reliability=reliability,
        durability=durability,
    )


def rclpy_type(msgtype: str) -> type:
    """The rclpy message class of ``pkg/msg/Name``.

    Raises:
        LookupError: the running ROS environment has no such type (message names it).
    """
    parts = msgtype.split("/")
    if len(parts) != 3 or not all(parts):
        raise LookupError(f"type {msgtype!r}: not of the form pkg/msg/Name")
    pkg, kind, name = parts
    try:
        module = importlib.import_module(f"{pkg}.{kind}")
        return getattr(module, name)  # type: ignore[no-any-return]
    except (ImportError, AttributeError) as err:
        raise LookupError(
            f"type {msgtype} is unknown to this ROS environment ({err.__class__.__name__}: {err})"
        ) from err
