"""``foxglove``: a live view of a running stack without RViz, over the Foxglove WebSocket protocol.

The bridge subscribes to the stack's topics with ``raw=True`` and forwards each message's CDR
bytes unchanged (no deserialisation in Python) on a Foxglove channel with message encoding
``cdr`` and schema encoding ``ros2msg``; the schema is the full definition built from the
installed ``.msg`` files (``msgdef.full_definition``), so the Foxglove app decodes par4_msgs as
well as the standard types. A message's log time is its receive time (``time.time_ns()``, ns
since the epoch). Topics are found by periodic discovery: one that appears later (a planner
started after the bridge) gets its channel when it is first seen with a publisher; a topic that
never appears is simply waited for.

The subscription's QoS follows the publishers seen at discovery (as ``ros2 bag record`` does):
best effort if any publisher is best effort (a reliable subscription would not match it),
transient local if all of them are (so the late-joiner history of ``pick_events`` arrives).

Use it from the command line (``foxglove [--topics a,b] [--port 8765] [--host 127.0.0.1]``, then
open ``ws://localhost:8765`` in the Foxglove app) or embed it in a node that is spun elsewhere::

    bridge = start_bridge(node, DEFAULT_TOPICS, port=8765)   # serving from here on
    ...
    bridge.stop()                                              # before node.destroy_node()
"""

from __future__ import annotations

import argparse
import importlib
import re
import socket
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass

import foxglove
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rclpy.utilities import remove_ros_args

from par4_driver.ros.compat import run_node
from par4_planner.ros.msgdef import MsgDefinitionError, full_definition

__all__ = [
    "DEFAULT_PORT",
    "DEFAULT_TOPICS",
    "BridgeError",
    "FoxgloveBridge",
    "main",
    "start_bridge",
    "subscription_qos",
]

#: What the live view shows by default: the robot, its pose and joints, the picks, the belt.
DEFAULT_TOPICS = (
    "robot_markers",
    "tcp_pose",
    "pick_events",
    "joint_states",
    "conveyor_sim/outcomes",
    "vision/objects",
    "conveyor/state",
)
DEFAULT_PORT = 8765
DEFAULT_HOST = "127.0.0.1"
_VOLATILE_DEPTH = 10
_TRANSIENT_DEPTH = 100  # late-joiner history taken from a transient-local publisher


class BridgeError(Exception):
    """The bridge cannot start: a bad topic name, a port in use, a type without a definition."""


@dataclass(frozen=True, slots=True)
class _Forward:
    """One forwarded topic: its Foxglove channel and the raw subscription feeding it."""

    type_name: str
    channel: foxglove.Channel
    subscription: Subscription


def subscription_qos(publishers: Sequence[TopicEndpointInfo]) -> QoSProfile:
    """Return the QoS that matches every publisher in ``publishers`` (at least one).

    Best effort if any publisher is best effort, else reliable; transient local (depth 100) if
    every publisher is transient local, else volatile (depth 10).
    """
    best_effort = any(
        p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for p in publishers
    )
    latched = bool(publishers) and all(
        p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=_TRANSIENT_DEPTH if latched else _VOLATILE_DEPTH,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def _message_class(type_name: str) -> type:
    """The rclpy message class of ``pkg/msg/Type``."""
    try:
        pkg, kind, name = type_name.split("/")
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)  # type: ignore[no-any-return]
    except (ValueError, ImportError, AttributeError) as err:
        raise BridgeError(f"message type {type_name} is not importable: {err}") from err


def _rcl_reason(err: Exception) -> str:
    """An rcl error message without the ``, at /path/file.c:73`` location."""
    return re.sub(r",? at \S+:\d+\s*$", "", str(err).strip())


class FoxgloveBridge:
    """A Foxglove WebSocket server fed by raw subscriptions of ``node`` (see ``start_bridge``).

    The node must be spun by the caller (its executor runs the subscriptions and the discovery
    timer). ``channels`` maps each forwarded topic (fully qualified) to its message type.
    """

    def __init__(
        self,
        node: Node,
        topics: Sequence[str],
        *,
        port: int,
        host: str,
        discovery_period: float,
    ) -> None:
        if not topics:
            raise BridgeError("no topics to forward: give at least one")
        if not 0 <= port <= 65535:
            raise BridgeError(f"port {port} is out of range (0-65535; 0 = any free port)")
        if not discovery_period > 0:
            raise BridgeError(f"discovery period {discovery_period} s must be > 0")
        self.node = node
        wanted: list[str] = []
        for topic in topics:
            try:
                name = node.resolve_topic_name(topic)
            except RuntimeError as err:
                raise BridgeError(f"bad topic name '{topic}': {_rcl_reason(err)}") from err
            if name not in wanted:
                wanted.append(name)
        self.topics: tuple[str, ...] = tuple(wanted)
        self._forwards: dict[str, _Forward] = {}
        self._failed: set[str] = set()  # topics whose type cannot be forwarded (said once)
        self._context = foxglove.Context()
        try:
            self._server = foxglove.start_server(
                name=f"par4 ({node.get_fully_qualified_name()})",
                host=host,
                port=port,
                context=self._context,
            )
        except RuntimeError as err:
            reason = str(err).removeprefix("FoxgloveError: ")
            raise BridgeError(f"cannot serve on {host}:{port}: {reason}") from err
        self.host = host
        self.port: int = self._server.port
        self._timer = node.create_timer(discovery_period, self.discover)
        self.discover()

    @property
    def url(self) -> str:
        """``ws://host:port`` of the server."""
        return f"ws://{self.host}:{self.port}"

    @property
    def channels(self) -> dict[str, str]:
        """Forwarded topic -> message type (``pkg/msg/Type``), in order of discovery."""
        return {topic: f.type_name for topic, f in self._forwards.items()}

    def waiting(self) -> list[str]:
        """The wanted topics that have no channel yet (not seen with a publisher)."""
        return [t for t in self.topics if t not in self._forwards and t not in self._failed]

    def discover(self) -> None:
        """Give every wanted topic that now has a publisher its channel and subscription."""
        missing = self.waiting()
        if not missing:
            return
        types = dict(self.node.get_topic_names_and_types())
        for topic in missing:
            if topic not in types:
                continue
            publishers = self.node.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only subscribers so far: their QoS says nothing about the data
            try:
                self._forward(topic, types[topic], publishers)
            except BridgeError as err:
                self._failed.add(topic)
                self.node.get_logger().error(f"{topic} is not forwarded: {err}")

    def _forward(
        self, topic: str, type_names: list[str], publishers: list[TopicEndpointInfo]
    ) -> None:
        type_name = type_names[0]
        if len(type_names) > 1:
            self.node.get_logger().warning(
                f"{topic} has several types {type_names}: forwarding {type_name}"
            )
        try:
            schema = full_definition(type_name)
        except MsgDefinitionError as err:
            raise BridgeError(str(err)) from err
        msg_class = _message_class(type_name)
        qos = subscription_qos(publishers)
        channel = foxglove.Channel(
            topic,
            schema=foxglove.Schema(name=type_name, encoding="ros2msg", data=schema.encode()),
            message_encoding="cdr",
            context=self._context,
        )

        def forward(data: bytes) -> None:
            channel.log(data, log_time=time.time_ns())

        sub = self.node.create_subscription(msg_class, topic, forward, qos, raw=True)
        self._forwards[topic] = _Forward(type_name, channel, sub)
        self.node.get_logger().info(
            f"forwarding {topic} ({type_name}, {qos.reliability.name.lower()}, "
            f"{qos.durability.name.lower()})"
        )

    def stop(self) -> None:
        """Stop serving: drop the subscriptions and the timer, close the channels, the server."""
        self.node.destroy_timer(self._timer)
        for fwd in self._forwards.values():
            self.node.destroy_subscription(fwd.subscription)
            fwd.channel.close()
        self._forwards.clear()
        self._server.stop()
        _wait_until_unbound(self.host, self.port)


def _wait_until_unbound(host: str, port: int, timeout: float = 2.0) -> None:
    """Return once nothing listens on ``host:port`` any more (at most ``timeout`` [s]).

    The SDK's ``stop()`` returns before its server task has closed the listening socket (about
    one stop in 300 here): a bridge restarted on the same port at once found it "in use". A bind
    with ``SO_REUSEADDR`` succeeds exactly when no socket listens there (connections left in
    TIME_WAIT do not count), without connecting to the server.
    """
    deadline = time.monotonic() + timeout
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    while True:
        with socket.socket(family, socket.SOCK_STREAM) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                probe.bind((host, port))
                return
            except OSError:
                if time.monotonic() > deadline:
                    raise BridgeError(
                        f"the server on {host}:{port} still listens {timeout} s after stop()"
                    ) from None
        time.sleep(0.005)


def start_bridge(
    node: Node,
    topics: Sequence[str] = DEFAULT_TOPICS,
    port: int = DEFAULT_PORT,
    *,
    host: str = DEFAULT_HOST,
    discovery_period: float = 1.0,
) -> FoxgloveBridge:
    """Serve ``topics`` over Foxglove WebSocket on ``host:port``; return the running bridge.

    Args:
        node: the node that subscribes; the caller spins it (its executor runs the forwarding
            callbacks and the discovery timer) and calls ``bridge.stop()`` before destroying it.
        topics: topic names, relative ones resolved in the node's namespace.
        port: TCP port; 0 picks a free one (``bridge.port`` says which).
        host: the address to bind; ``0.0.0.0`` to let other machines connect.
        discovery_period: how often topics not yet seen are looked for [s].

    Raises:
        BridgeError: a bad topic name or option, or the port cannot be bound (in use).
    """
    return FoxgloveBridge(node, topics, port=port, host=host, discovery_period=discovery_period)


def _parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="foxglove",
        description="Serve the running stack's topics to the Foxglove app "
        "(open ws://localhost:PORT in it). ROS arguments go after --ros-args.",
    )
    parser.add_argument(
        "--topics",
        default=",".join(DEFAULT_TOPICS),
        help="comma-separated topics to forward (default: %(default)s)",
    )
    parser.add_argument(
        "--port", type=int, default=DEFAULT_PORT, help="TCP port, 0 = any free (default: 8765)"
    )
    parser.add_argument(
        "--host",
        default=DEFAULT_HOST,
        help="address to bind (default: %(default)s; 0.0.0.0 for other machines)",
    )
    parser.add_argument(
        "--discovery-period",
        type=float,
        default=1.0,
        help="seconds between looks for topics not yet seen (default: %(default)s)",
    )
    ns = parser.parse_args(argv)
    ns.topics = [t.strip() for t in ns.topics.split(",") if t.strip()]
    if not ns.topics:
        parser.error("--topics: give at least one topic")
    if not 0 <= ns.port <= 65535:
        parser.error(f"--port {ns.port}: out of range (0-65535)")
    if not ns.discovery_period > 0:
        parser.error(f"--discovery-period {ns.discovery_period}: must be > 0")
    return ns


def main(args: list[str] | None = None) -> None:
    """Entry point of the ``foxglove`` executable; exits 1 with the reason if it cannot serve."""
    argv = list(sys.argv if args is None else args)
    opts = _parse_args(remove_ros_args(argv)[1:])
    bridges: list[FoxgloveBridge] = []

    def make_node() -> Node:
        node = Node("par4_foxglove")
        try:
            bridge = start_bridge(
                node,
                opts.topics,
                opts.port,
                host=opts.host,
                discovery_period=opts.discovery_period,
            )
        except BridgeError:
            node.destroy_node()
            raise
        bridges.append(bridge)
        print(f"foxglove ready on {bridge.url}", flush=True)
        if bridge.waiting():
            node.get_logger().info(f"waiting for {', '.join(bridge.waiting())}")
        return node

    def cleanup(node: Node) -> None:
        for bridge in bridges:
            bridge.stop()

    try:
        run_node(make_node, args=argv, cleanup=cleanup)
    except BridgeError as err:
        print(f"foxglove: error: {err}", file=sys.stderr, flush=True)
        sys.exit(1)


if __name__ == "__main__":
    main()
