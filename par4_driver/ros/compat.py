"""Workarounds for known bugs of the pinned rclpy (7.1.6, the newest Jazzy wheel on PyPI).

Each one names the upstream issue; drop it when the pin moves past the fix.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable

import rclpy
from rclpy.action import ActionClient as _RclpyActionClient
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["ActionClient", "run_node"]


def run_node(
    make_node: Callable[[], Node],
    args: list[str] | None = None,
    make_executor: Callable[[], Executor] = SingleThreadedExecutor,
    cleanup: Callable[[Node], None] | None = None,
) -> None:
    """Init rclpy, spin the node until SIGINT / SIGTERM, clean up: the entry point of a node.

    A signal that lands while rclpy converts a taken message (pybind11) surfaces as
    ``RuntimeError: Unable to convert call argument '0' to Python object`` instead of
    ``KeyboardInterrupt`` and the node exited with status 1 on a clean shutdown under load
    (seen in CI; ros/joint_state_publisher#117). The signals are recorded here, before
    ``rclpy.init`` installs its handlers (which chain to these), so an error raised after a
    shutdown signal ends the node normally and any other error still propagates. SIGTERM
    shuts down as SIGINT does (cleanup runs: the driver stops its control loop first).
    """
    signalled = threading.Event()

    def on_signal(signum: int, frame) -> None:
        if signalled.is_set():
            return  # shutting down already: a second signal must not break the cleanup
        signalled.set()
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        executor = make_executor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if not signalled.is_set():
            raise
    finally:
        if node is not None:
            if cleanup is not None:
                cleanup(node)
            node.destroy_node()
        rclpy.try_shutdown()


class ActionClient(_RclpyActionClient):
    """``rclpy.action.ActionClient`` without the lost-response race (ros2/rclpy#1123).

    ``send_goal_async`` (and the cancel / result requests) send the request, then record its
    sequence number. When the executor runs in another thread and the server answers fast,
    the response can be processed in between: rclpy logs "Ignoring unexpected goal response"
    and the future never completes. The fix upstream (ros2/rclpy#1308, backported in #1519)
    is not in 7.1.6. Here a lock covers send + record, and ``execute`` passes through the same
    lock first: a response is only ever handled once its request is on record.

    Its goal, result and cancel services keep up to 1000 messages instead of rclpy's default
    10: a client that sends a burst of goals gets a burst of responses and results (49 goals
    preempted within milliseconds), and a depth of 10 silently dropped most of them.
    """

    DEEP = QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
    )

    def __init__(self, *args, **kwargs) -> None:
        self._request_lock = threading.RLock()
        for key in (
            "goal_service_qos_profile",
            "result_service_qos_profile",
            "cancel_service_qos_profile",
        ):
            kwargs.setdefault(key, self.DEEP)
        super().__init__(*args, **kwargs)

    def send_goal_async(self, *args, **kwargs):
        with self._request_lock:
            return super().send_goal_async(*args, **kwargs)

    def _cancel_goal_async(self, *args, **kwargs):
        with self._request_lock:
            return super()._cancel_goal_async(*args, **kwargs)

    def _get_result_async(self, *args, **kwargs):
        with self._request_lock:
            return super()._get_result_async(*args, **kwargs)

    async def execute(self, taken_data):
        # The response was taken, so its request was sent: wait until it is on record.
        with self._request_lock:
            pass
        return await super().execute(taken_data)
