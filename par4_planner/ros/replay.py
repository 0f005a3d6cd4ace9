"""The ``replay`` executable: plays a recorded bag's tracker and conveyor topics into the stack.

``ros2 run par4_driver replay BAG [--topics T ...] [--rate R] [--start-offset S] [--duration S]
[--loop] [--remap FROM:=TO ...] [--clock] [--delay S] [--wait-for-subscribers]``

Plays ``vision/objects``, ``conveyor/state`` and ``conveyor_sim/truth`` by default, with the
recorded timing (log-time order, scaled by ``--rate``), from ``--start-offset`` seconds into
the bag, for ``--duration`` seconds of it (default: to its end). Every stamp in the messages is
shifted by one constant so that the first message played is stamped as if captured now (the
planner's latency compensation stays right); with ``--clock`` the stamps stay as recorded and
the recorded time is published on ``/clock`` for a stack on sim time (``use_sim_time``).
``--loop`` plays it again and again with increasing stamps, object ids suffixed ``~<loop>`` and
the belt running on (see ``par4_planner.bags.playback``). The publishers offer the recorded QoS
(transient local for the truth). ``--delay`` (1 s) waits for discovery after creating the
publishers, before the first message; ``--wait-for-subscribers`` then waits until every played
topic has a subscriber.

A bag from elsewhere: its own type definitions are used; topics not chosen are listed and
ignored, a type the running ROS does not have (or defines differently) is listed and skipped,
stamps that go back are reported (played in log-time order). A truncated or corrupt file is
played as far as it can be read, with a message naming the file and what could be read. Prints
``replay ready`` before the delay, progress about once per second, a summary at the end. Exit
status 0 when something was played, 1 when nothing could be, 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import rclpy
from builtin_interfaces.msg import Time
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

from par4_planner.bags.errors import BagError
from par4_planner.bags.playback import Playback, PlayOptions, belt_span, stamp_disorder
from par4_planner.bags.reader import BagContents, read_bag
from par4_planner.bags.recorder import normalise_topic
from par4_planner.bags.rewrite import rewrite_cdr
from par4_planner.ros.bagutil import StopFlag, rclpy_profile, rclpy_type, split_ros_args

__all__ = ["DEFAULT_REPLAY_TOPICS", "main", "parse_args"]

DEFAULT_REPLAY_TOPICS = ("/vision/objects", "/conveyor/state", "/conveyor_sim/truth")
CLOCK_PERIOD = 0.01  # [s] between /clock messages while waiting


def parse_args(argv: list[str]) -> argparse.Namespace:
    """The command line (without ROS arguments); exits 2 with a message when it is wrong."""
    p = argparse.ArgumentParser(prog="replay", description=__doc__.split("\n\n")[0])
    p.add_argument("bag", type=Path, help="bag directory (or a bare .mcap file)")
    p.add_argument("--topics", nargs="+", help="topics to play (default: tracker and conveyor)")
    p.add_argument("--rate", type=float, default=1.0, help="speed factor (1)")
    p.add_argument("--start-offset", type=float, default=0.0, help="skip the first S seconds")
    p.add_argument(
        "--duration", type=float, default=0.0, help="play at most S seconds of the bag (0: all)"
    )
    p.add_argument("--loop", action="store_true", help="play again and again")
    p.add_argument(
        "--remap", action="append", default=[], metavar="FROM:=TO", help="publish FROM on TO"
    )
    p.add_argument("--clock", action="store_true", help="publish the recorded time on /clock")
    p.add_argument("--delay", type=float, default=1.0, help="wait before the first message [s]")
    p.add_argument(
        "--wait-for-subscribers",
        action="store_true",
        help="after the delay, wait until every played topic has a subscriber",
    )
    args = p.parse_args(argv)
    try:
        args.options = PlayOptions(
            args.rate, args.start_offset, args.loop, args.clock, args.duration
        )
        args.topics = [normalise_topic(t) for t in (args.topics or DEFAULT_REPLAY_TOPICS)]
        remaps = {}
        for r in args.remap:
            src, sep, dst = r.partition(":=")
            if not sep:
                raise ValueError(f"--remap {r!r}: expected FROM:=TO")
            remaps[normalise_topic(src)] = normalise_topic(dst)
        args.remaps = remaps
    except ValueError as err:
        p.error(str(err))
    if not args.delay >= 0:
        p.error(f"--delay {args.delay}: must be >= 0 s")
    return args


def _playable(bag: BagContents, wanted: list[str]) -> dict[str, tuple[str, type]]:
    """topic → (msgtype, rclpy class) for the wanted topics that can be played; says why not."""
    out = {}
    for name, topic in sorted(bag.topics.items()):
        if name not in wanted:
            print(f"replay: {name} ({topic.msgtype}, {topic.count} messages): not played")
    for name in wanted:
        topic = bag.topics.get(name)
        if topic is None:
            print(f"replay: {name} is not in the bag")
            continue
        why = bag.compatible(topic.msgtype)
        if why is None:
            try:
                out[name] = (topic.msgtype, rclpy_type(topic.msgtype))
                continue
            except LookupError as err:
                why = str(err)
        print(f"replay: {name} skipped: {why}")
    return out


def main(args: list[str] | None = None) -> None:
    """Entry point of the ``replay`` executable."""
    argv = sys.argv if args is None else args
    own, ros_argv = split_ros_args(argv)
    opts = parse_args(own)
    try:
        bag = read_bag(opts.bag, opts.topics)
    except BagError as err:
        print(f"replay: {err}: nothing played", file=sys.stderr, flush=True)
        raise SystemExit(1) from err
    for problem in bag.problems:
        print(f"replay: warning: {problem}", flush=True)
    topics = _playable(bag, opts.topics)
    assert bag.typestore is not None
    messages = [m for m in bag.messages if m.topic in topics]
    if not messages:
        print(
            f"replay: nothing to play in {opts.bag} (topics {', '.join(opts.topics)})",
            file=sys.stderr,
            flush=True,
        )
        raise SystemExit(1)
    msgtypes = {name: t for name, (t, _) in topics.items()}
    for name, n in stamp_disorder(bag.typestore, messages, msgtypes).items():
        print(f"replay: {name}: {n} header stamps go back in time: played in log-time order")

    stop = StopFlag()
    rclpy.init(args=ros_argv, signal_handler_options=SignalHandlerOptions.NO)
    node = Node("par4_replay")
    published, skipped = 0, 0
    started = time.monotonic()
    try:
        pubs = {
            name: node.create_publisher(
                cls,
                opts.remaps.get(name, name),
                rclpy_profile(list(bag.topics[name].offered_qos), name),
            )
            for name, (_, cls) in topics.items()
        }
        clock = node.create_publisher(Clock, "/clock", 10) if opts.clock else None
        counts = {name: 0 for name in topics}
        belt = belt_span(bag.typestore, messages, msgtypes)
        span = PlayOptions(start_offset=opts.options.start_offset, duration=opts.options.duration)
        first = Playback(messages, span, 0)
        print(
            f"replay ready: {len(first.messages)} messages on {', '.join(topics)} "
            f"({first.span:.1f} s of {opts.bag}, rate {opts.options.rate}"
            f"{', loop' if opts.options.loop else ''})",
            flush=True,
        )
        deadline = time.monotonic() + opts.delay
        while not stop and time.monotonic() < deadline:
            time.sleep(0.02)
        said = 0.0
        while opts.wait_for_subscribers and not stop:
            alone = [t for t, pub in pubs.items() if pub.get_subscription_count() == 0]
            if not alone:
                break
            if time.monotonic() - said >= 2.0:
                said = time.monotonic()
                print(f"replay: waiting for subscribers of {', '.join(alone)}", flush=True)
            time.sleep(0.02)
        # stamps are shifted to the start of play, after the delay
        play = Playback(messages, opts.options, node.get_clock().now().nanoseconds, belt)
        start = last_progress = time.monotonic()
        loop = 0

        def tick_clock(sim_ns: int) -> None:
            if clock is not None:
                clock.publish(Clock(clock=Time(sec=sim_ns // 10**9, nanosec=sim_ns % 10**9)))

        for item in play:
            if stop:
                break
            loop = item.loop
            while (wait := start + item.due - time.monotonic()) > 0 and not stop:
                if clock is not None:
                    elapsed = time.monotonic() - start
                    tick_clock(play.t0 + round(elapsed * opts.options.rate * 1e9))
                time.sleep(min(wait, CLOCK_PERIOD))
            if stop:
                break
            msg = item.message
            try:
                data = rewrite_cdr(bag.typestore, msgtypes[msg.topic], msg.data, item.rewrite)
            except Exception as err:  # a corrupt message is skipped, never fatal
                skipped += 1
                print(f"replay: a {msg.topic} message at {msg.log_time} ns skipped: {err!r}")
                continue
            tick_clock(item.clock_ns)
            pubs[msg.topic].publish(data)
            published += 1
            counts[msg.topic] += 1
            now = time.monotonic()
            if now - last_progress >= 1.0:
                last_progress = now
                done = ", ".join(f"{t} {n}" for t, n in counts.items())
                print(
                    f"replay: {now - start:.1f} s, loop {loop}, {published} messages: {done}",
                    flush=True,
                )
        # reliable messages still in flight, and late joiners of the transient-local truth
        linger = time.monotonic() + 0.5
        while not stop and time.monotonic() < linger:
            time.sleep(0.02)
    finally:
        how = f"stopped on {stop.signal}" if stop.signal else "done"
        print(
            f"replay {how}: {published} messages in {time.monotonic() - started:.1f} s"
            + (f", {skipped} skipped" if skipped else ""),
            flush=True,
        )
        node.destroy_node()
        rclpy.try_shutdown()
    if not published and not stop:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
