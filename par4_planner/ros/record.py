"""The ``record`` executable: the stack's topics into a rosbag2 directory (mcap or sqlite3).

``ros2 run par4_driver record [-o DIR] [--storage mcap|sqlite3] [--topics T ...] [--duration S]``

Subscribes each chosen topic raw (the CDR bytes rclpy receives are written as they are, never
re-serialised) once it has a publisher: discovery runs every 0.25 s, so a topic that appears
later is picked up then. The subscription takes the publishers' reliability and durability (a
transient-local topic such as ``pick_events`` is subscribed transient local with a depth of
10 000, that of ``EVENTS_QOS``, so its history reaches the bag; rmw reports no publisher
depth), and their QoS profiles are stored in the metadata. Prints ``record ready`` once the
topics there at start-up are subscribed (or after 1 s), one line per topic subscribed, and a
progress line about once per second. SIGINT or SIGTERM (or ``--duration``) ends it with a
complete bag (summary, index, ``metadata.yaml``). Exit status 0, 2 for bad arguments (an
existing output, an unknown storage).
"""

from __future__ import annotations

import argparse
import sys
import time
from datetime import datetime
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from par4_planner.bags.errors import BagError
from par4_planner.bags.recorder import (
    DEFAULT_RECORD_TOPICS,
    BagRecorder,
    Storage,
    normalise_topic,
)
from par4_planner.ros.bagutil import StopFlag, qos_from_rclpy, rclpy_type, split_ros_args

__all__ = ["RecordNode", "main", "parse_args"]

DISCOVERY_PERIOD = 0.25  # [s]
READY_AFTER = 1.0  # [s] at most before "record ready"


def parse_args(argv: list[str]) -> argparse.Namespace:
    """The command line (without ROS arguments); exits 2 with a message when it is wrong."""
    p = argparse.ArgumentParser(prog="record", description=__doc__.split("\n\n")[0])
    p.add_argument("-o", "--output", type=Path, help="bag directory (default rosbag2_<date>)")
    p.add_argument(
        "-s", "--storage", default="mcap", choices=[s.value for s in Storage], help="(mcap)"
    )
    p.add_argument("--topics", nargs="+", help="topics to record (default: the stack's)")
    p.add_argument(
        "--duration", type=float, default=0.0, help="stop after this long [s] (0 = at a signal)"
    )
    args = p.parse_args(argv)
    if not args.duration >= 0:
        p.error(f"--duration {args.duration}: must be >= 0 s")
    try:
        args.topics = [normalise_topic(t) for t in (args.topics or DEFAULT_RECORD_TOPICS)]
    except ValueError as err:
        p.error(str(err))
    if args.output is None:
        args.output = Path(f"rosbag2_{datetime.now():%Y_%m_%d-%H_%M_%S}")
    return args


class RecordNode(Node):
    """Subscribes the wanted topics raw as their publishers appear; writes to a ``BagRecorder``."""

    def __init__(self, recorder: BagRecorder, topics: list[str]) -> None:
        super().__init__("par4_record")
        self.recorder = recorder
        self.wanted = list(dict.fromkeys(topics))
        self.subscribed: dict[str, str] = {}
        self.refused: dict[str, str] = {}
        self.started = time.monotonic()
        self.ready = False
        self.create_timer(DISCOVERY_PERIOD, self.discover)

    def discover(self) -> None:
        """Subscribe every wanted topic that has publishers now; say ``record ready`` once."""
        for topic in self.wanted:
            if topic in self.subscribed or topic in self.refused:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if infos:
                self._subscribe(topic, infos)
        waiting = [t for t in self.wanted if t not in self.subscribed and t not in self.refused]
        if not self.ready and (not waiting or time.monotonic() - self.started >= READY_AFTER):
            self.ready = True
            print(
                f"record ready: recording {len(self.subscribed)} of {len(self.wanted)} topics "
                f"into {self.recorder.output} ({Storage(self.recorder.storage).value})"
                + (f"; waiting for {', '.join(waiting)}" if waiting else ""),
                flush=True,
            )

    def _subscribe(self, topic: str, infos: list) -> None:
        types = sorted({i.topic_type for i in infos})
        msgtype = types[0]
        if len(types) > 1:
            print(f"record: {topic} has publishers of types {types}: recording {msgtype}")
            infos = [i for i in infos if i.topic_type == msgtype]
        try:
            cls = rclpy_type(msgtype)
            self.recorder.add_topic(topic, msgtype, [qos_from_rclpy(i.qos_profile) for i in infos])
        except (LookupError, BagError) as err:
            self.refused[topic] = str(err)
            print(f"record: {topic} not recorded: {err}", flush=True)
            return
        profiles = [i.qos_profile for i in infos]
        reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in profiles)
        latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in profiles)
        qos = QoSProfile(
            depth=max([10000 if latched else 1000] + [q.depth for q in profiles]),
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        self.create_subscription(
            cls, topic, lambda data, t=topic: self._on_message(t, data), qos, raw=True
        )
        self.subscribed[topic] = msgtype
        how = ("reliable" if reliable else "best effort") + ", "
        how += "transient local" if latched else "volatile"
        print(f"record: subscribed {topic} ({msgtype}, {how})", flush=True)

    def _on_message(self, topic: str, data: bytes) -> None:
        self.recorder.write(topic, self.get_clock().now().nanoseconds, data)


def main(args: list[str] | None = None) -> None:
    """Entry point of the ``record`` executable."""
    argv = sys.argv if args is None else args
    own, ros_argv = split_ros_args(argv)
    opts = parse_args(own)
    recorder = BagRecorder(opts.output, Storage(opts.storage))
    try:
        recorder.open()
    except BagError as err:
        print(f"record: {err}", file=sys.stderr, flush=True)
        raise SystemExit(2) from err
    stop = StopFlag()
    rclpy.init(args=ros_argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    started = time.monotonic()
    try:
        node = RecordNode(recorder, opts.topics)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        last = started
        while not stop:
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            if now - last >= 1.0:
                last = now
                print(recorder.progress(now - started), flush=True)
            if opts.duration and now - started >= opts.duration:
                break
    finally:
        recorder.close()
        how = f"on {stop.signal}" if stop.signal else "after --duration"
        print(f"record stopped {how}: {recorder.progress(time.monotonic() - started)}", flush=True)
        print(f"record: bag complete: {recorder.output}", flush=True)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
