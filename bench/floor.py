"""This machine's floor, run beside the stack by ``bench_driver.py`` (same run, same load).

- ``loop``: a bare ``SCHED_FIFO`` 50 Python loop, GC disabled, that does nothing but wait for
  1 ms deadlines (sleep, then spin the last 0.2 ms: the floor of ENVIRONMENT.md). It counts its
  periods longer than 1.5 ms exactly as the driver's ``LoopStats`` does and, at SIGINT, prints
  one JSON line: the monotonic times and lengths of those overruns, its period count and its CPU
  time.
- ``relay``: a bare rclpy node that republishes every ``joint_states`` as a
  ``geometry_msgs/PoseStamped`` on ``floor/relay_pose`` with the same header stamp (the state
  node minus its DGM): the latency floor of a subscribe → publish hop in rclpy on this machine.
- ``busy``: one process that spins at normal priority (the competing load, one per core).

Usage: ``python bench/floor.py loop|relay|busy``; each runs until SIGINT.
"""

from __future__ import annotations

import gc
import json
import os
import signal
import sys
import time

PERIOD = 1e-3
SPIN = 2e-4


def bare_loop() -> None:
    """Wait for 1 ms deadlines until SIGINT; print the overruns as JSON."""
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
        sched = "SCHED_FIFO 50"
    except (PermissionError, OSError):
        sched = "normal"
    gc.disable()
    print(f"bare loop ready ({sched})", flush=True)
    overruns: list[float] = []
    n = 0
    cpu0 = time.process_time()
    t0 = last = next_t = time.monotonic()
    while not stop:
        next_t += PERIOD
        remaining = next_t - time.monotonic()
        if remaining > SPIN + 5e-5:
            time.sleep(remaining - SPIN)
        while time.monotonic() < next_t:
            pass
        now = time.monotonic()
        if now - last > 1.5 * PERIOD:
            overruns.append((now, now - last))  # when, and how long the period was [s]
        last = now
        n += 1
        if now - next_t > PERIOD:  # fell behind by a whole period: resynchronise (as the driver)
            next_t = now
    wall = time.monotonic() - t0
    out = {"overruns": overruns, "periods": n, "wall": wall, "cpu": time.process_time() - cpu0}
    print(json.dumps(out), flush=True)


def relay() -> None:
    """Republish each joint state as a PoseStamped (same stamp) until SIGINT."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node("par4_floor_relay")
    pub = node.create_publisher(PoseStamped, "floor/relay_pose", 10)

    def on_js(msg: JointState) -> None:
        out = PoseStamped()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = "par4_base"
        out.pose.position.x = float(msg.position[0]) if msg.position else 0.0
        out.pose.orientation.w = 1.0
        pub.publish(out)

    node.create_subscription(JointState, "joint_states", on_js, qos_profile_sensor_data)
    print("relay ready", flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def busy() -> None:
    """Spin at normal priority until SIGINT."""
    signal.signal(signal.SIGINT, lambda *_: sys.exit(0))
    print("busy ready", flush=True)
    while True:
        pass


if __name__ == "__main__":
    {"loop": bare_loop, "relay": relay, "busy": busy}[sys.argv[1]]()
