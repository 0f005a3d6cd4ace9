"""Helpers of the bag tests: the bundled bag, synthetic bags written with rosbags, a listener."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import StoragePlugin, Writer
from rosutil import REPO

from par4_planner.bags.typestore import par4_typestore

BUNDLED = REPO / "data" / "conveyor_150ppm"
RELIABLE = QoSProfile(
    depth=5000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)
STORE = par4_typestore()
T = STORE.types


def stamp(ns: int):
    return T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def header(ns: int):
    return T["std_msgs/msg/Header"](stamp=stamp(ns), frame_id="par4_base")


def belt_state(ns: int, position: float, velocity: float = 0.5):
    vec = T["geometry_msgs/msg/Vector3"](x=1.0, y=0.0, z=0.0)
    return T["par4_msgs/msg/ConveyorState"](
        header=header(ns), position=position, velocity=velocity, direction=vec, running=True
    )


def frame(ns: int, oid: str, x: float, belt: float):
    pt = T["geometry_msgs/msg/Point"](x=x, y=0.0, z=-0.7)
    nan = float("nan")
    obj = T["par4_msgs/msg/TrackedObject"](
        id=oid,
        class_name="box",
        stamp=stamp(ns),
        position=pt,
        yaw=0.1,
        velocity=T["geometry_msgs/msg/Vector3"](x=nan, y=nan, z=nan),
        belt_position=belt,
        confidence=1.0,
    )
    return T["par4_msgs/msg/TrackedObjectArray"](header=header(ns), objects=[obj])


def truth(ns: int, oid: str, x: float, belt: float):
    pt = T["geometry_msgs/msg/Point"](x=x, y=0.0, z=-0.7)
    return T["par4_msgs/msg/ObjectTruth"](
        header=header(ns),
        object_id=oid,
        class_name="box",
        position=pt,
        yaw=0.1,
        symmetry=1.5707963267948966,
        belt_position=belt,
        belt_travel=belt,
    )


def write_bag(
    path: Path,
    messages: Iterable[tuple[str, int, object]],
    storage: str = "mcap",
    store=STORE,
) -> Path:
    """A bag of (topic, log time [ns], rosbags message); topics in order of appearance."""
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    conns: dict[str, object] = {}
    with Writer(path, version=9, storage_plugin=plugin) as w:
        for topic, t, msg in messages:
            msgtype = msg.__msgtype__  # type: ignore[attr-defined]
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=store)
            w.write(conns[topic], t, store.serialize_cdr(msg, msgtype))
    return path


@dataclass
class Heard:
    """Messages a listener received on one topic, with their receive times [s, ROS clock]."""

    messages: list = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def __len__(self) -> int:
        return len(self.messages)


def listen(node, msg_type, topic: str, qos=RELIABLE) -> Heard:
    heard = Heard()

    def on(msg) -> None:
        with heard.lock:
            heard.messages.append(msg)
            heard.times.append(node.get_clock().now().nanoseconds * 1e-9)

    node.create_subscription(msg_type, topic, on, qos)
    return heard


def ns_of(t) -> int:
    return t.sec * 10**9 + t.nanosec


def wait_exit(proc, timeout: float) -> int:
    """Wait for a RosProcess to end by itself; its exit status."""
    deadline = time.monotonic() + timeout
    while proc.proc.poll() is None:
        if time.monotonic() > deadline:
            raise TimeoutError(f"{proc.name} still running after {timeout} s:\n{proc.output}")
        time.sleep(0.05)
    return proc.proc.returncode
