"""A small rclpy client of the driver and state nodes (used by the demo and the benchmarks).

Sends planned trajectories through ``execute_trajectory`` and records what comes back. Starting
the nodes themselves is ``par4_planner.ros.processes`` (re-exported here for the callers that
imported it from this module).
"""

from __future__ import annotations

import threading
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from par4_driver.model.config import JOINT_NAMES
from par4_driver.ros.compat import ActionClient
from par4_driver.ros.conversions import point_msg, seconds_to_time
from par4_msgs.action import ExecuteTrajectory
from par4_planner.motion.trajectory import TrajectorySamples
from par4_planner.ros.processes import installed_executable, start_node, stop_node

__all__ = ["StackClient", "installed_executable", "start_node", "stop_node", "trajectory_msg"]

JOINTS = list(JOINT_NAMES)


def trajectory_msg(
    samples: TrajectorySamples,
    start: float | None = None,
    *,
    every: int = 1,
    with_effort: bool = True,
) -> JointTrajectory:
    """A JointTrajectory of planned samples (times from 0), in the driver's joint order.

    Args:
        samples: resolved samples (``t``, ``q``, ``qd``, ``qdd``, ``tau``).
        start: ROS time of the first point [s] (header.stamp); None: start on arrival.
        every: keep every ``every``-th sample.
        with_effort: send the planned torques as feed-forward efforts.
    """
    msg = JointTrajectory()
    msg.joint_names = JOINTS
    msg.points = [
        point_msg(
            samples.q[k],
            samples.qd[k],
            samples.qdd[k],
            samples.tau[k] if with_effort else None,
            samples.t[k],
        )
        for k in range(0, len(samples.t), every)
    ]
    if start is not None:
        msg.header.stamp = seconds_to_time(start)
    return msg


class StackClient:
    """Action client + recorders of joint_states and tcp_pose, spun in a background thread."""

    def __init__(self, name: str = "par4_client", *, poses: bool = True) -> None:
        if not rclpy.ok():
            rclpy.init()
        self.node = rclpy.create_node(name)
        self.action = ActionClient(self.node, ExecuteTrajectory, "execute_trajectory")
        self.joint_states: list[tuple[float, float, JointState]] = []  # (arrival, stamp, msg)
        self.poses: list[tuple[float, float, PoseStamped]] = []
        self.js_published: dict[float, float] = {}  # header stamp -> publication time [s]
        # best effort: a recorder must never make the driver wait for acknowledgements
        self.node.create_subscription(
            JointState, "joint_states", self._on_js, qos_profile_sensor_data
        )
        if poses:
            self.node.create_subscription(PoseStamped, "tcp_pose", self._on_pose, 200)
        self._enable = None
        # one thread: rclpy's MultiThreadedExecutor spins on a topic ready while the node's
        # (mutually exclusive) group is busy, starving this process (demo goals sent late)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    @staticmethod
    def _stamp(msg) -> float:
        return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9

    # Arrival = the middleware's reception time (rmw ``received_timestamp``, system clock [s]):
    # unlike the callback's own clock it does not include this client's executor backlog.
    # For joint states the publication time (``source_timestamp``) is kept as well.
    def _on_js(self, msg: JointState, info) -> None:
        self.joint_states.append((info["received_timestamp"] * 1e-9, self._stamp(msg), msg))
        self.js_published[self._stamp(msg)] = info["source_timestamp"] * 1e-9

    def _on_pose(self, msg: PoseStamped, info) -> None:
        self.poses.append((info["received_timestamp"] * 1e-9, self._stamp(msg), msg))

    def enable(self, timeout: float = 5.0) -> str:
        """Call the driver's ``~/enable`` (holds the current position; clears a fault)."""
        if self._enable is None:
            self._enable = self.node.create_client(Trigger, "par4_driver/enable")
        if not self._enable.wait_for_service(timeout_sec=timeout):
            raise RuntimeError("par4_driver/enable service not found")
        fut = self._enable.call_async(Trigger.Request())
        t_end = time.monotonic() + timeout
        while not fut.done():
            if time.monotonic() > t_end:
                raise TimeoutError("par4_driver/enable did not answer")
            time.sleep(0.001)
        return fut.result().message

    def now(self) -> float:
        """ROS time [s]."""
        return self.node.get_clock().now().nanoseconds * 1e-9

    def wait_ready(self, timeout: float = 30.0) -> None:
        if not self.action.wait_for_server(timeout_sec=timeout):
            raise RuntimeError("execute_trajectory action server not found")
        t_end = time.monotonic() + timeout
        while not self.joint_states and time.monotonic() < t_end:
            time.sleep(0.01)

    def trajectory(
        self, samples: TrajectorySamples, start: float | None = None
    ) -> JointTrajectory:
        """``trajectory_msg`` of the samples, stamped at ROS time ``start`` [s] if given."""
        return trajectory_msg(samples, start)

    def send(self, traj: JointTrajectory, timeout: float = 10.0):
        goal = ExecuteTrajectory.Goal()
        goal.trajectory = traj
        fut = self.action.send_goal_async(goal)
        t_end = time.monotonic() + timeout
        while not fut.done():
            if time.monotonic() > t_end:
                raise TimeoutError("goal not answered")
            time.sleep(0.001)
        handle = fut.result()
        if not handle.accepted:
            raise RuntimeError("goal not accepted")
        return handle

    @staticmethod
    def result(handle, timeout: float = 30.0):
        fut = handle.get_result_async()
        t_end = time.monotonic() + timeout
        while not fut.done():
            if time.monotonic() > t_end:
                raise TimeoutError("no result")
            time.sleep(0.001)
        return fut.result().result

    def measured(
        self, t0: float, t1: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Stamps, q, q̇, effort of the joint states stamped in [t0, t1]."""
        rows = [(s, m) for _, s, m in self.joint_states if t0 <= s <= t1]
        t = np.array([s for s, _ in rows])
        idx = [[m.name.index(n) for n in JOINTS] for _, m in rows]
        q = np.array([[m.position[i] for i in ix] for (_, m), ix in zip(rows, idx, strict=True)])
        qd = np.array([[m.velocity[i] for i in ix] for (_, m), ix in zip(rows, idx, strict=True)])
        ef = np.array([[m.effort[i] for i in ix] for (_, m), ix in zip(rows, idx, strict=True)])
        return t, q, qd, ef

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(2.0)
        self.action.destroy()
        self.node.destroy_node()
        rclpy.try_shutdown()
