"""A second ROS process for the foundation tests: topic echo, RequestPick, ExecuteTrajectory.

Start: ``python foundation_peer.py --ros-args -p role:=echo|service|action``. Prints ``peer ready``
once its endpoints exist. Its behaviour is deterministic so the test can predict every answer.
"""

from __future__ import annotations

import time

import rclpy
from builtin_interfaces.msg import Time
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node

from par4_msgs.action import ExecuteTrajectory
from par4_msgs.msg import TrackedObjectArray
from par4_msgs.srv import RequestPick


class Peer(Node):
    """Echo / service / action peer, selected by the ``role`` parameter."""

    def __init__(self) -> None:
        super().__init__("foundation_peer")
        role = self.declare_parameter("role", "echo").value
        group = ReentrantCallbackGroup()
        if role == "echo":
            self._pub = self.create_publisher(TrackedObjectArray, "objects_out", 10)
            self.create_subscription(TrackedObjectArray, "objects_in", self._pub.publish, 10)
        elif role == "service":
            self.create_service(RequestPick, "request_pick", self._on_request)
        elif role == "action":
            self._server = ActionServer(
                self,
                ExecuteTrajectory,
                "execute_trajectory",
                execute_callback=self._execute,
                goal_callback=self._on_goal,
                cancel_callback=lambda _goal: CancelResponse.ACCEPT,
                callback_group=group,
            )
        else:
            raise SystemExit(f"unknown role '{role}' (echo, service or action)")
        self.get_logger().info(f"peer ready: role={role}")

    def _on_request(
        self, req: RequestPick.Request, res: RequestPick.Response
    ) -> RequestPick.Response:
        # Deterministic answer: accept iff the id is non-empty; pick time = capture + 0.5 s.
        ok = bool(req.object.id)
        res.accepted = ok
        res.code = RequestPick.Response.ACCEPTED if ok else RequestPick.Response.INVALID
        res.reason = "" if ok else "object.id is empty"
        stamp = req.object.stamp
        nanos = stamp.sec * 10**9 + stamp.nanosec + 500_000_000
        res.expected_pick_time = Time(sec=nanos // 10**9, nanosec=nanos % 10**9) if ok else Time()
        res.queue_length = len(req.object.id)
        return res

    def _on_goal(self, goal: ExecuteTrajectory.Goal) -> GoalResponse:
        return GoalResponse.ACCEPT if goal.trajectory.points else GoalResponse.REJECT

    def _execute(self, handle):
        points = handle.request.trajectory.points
        result = ExecuteTrajectory.Result()
        for i, point in enumerate(points):
            if handle.is_cancel_requested:
                handle.canceled()
                result.error_code = ExecuteTrajectory.Result.CANCELED
                result.error_string = f"canceled at point {i}"
                return result
            fb = ExecuteTrajectory.Feedback()
            fb.joint_names = list(handle.request.trajectory.joint_names)
            fb.desired = point
            fb.progress = (i + 1) / len(points)
            handle.publish_feedback(fb)
            time.sleep(0.02)
        handle.succeed()
        result.error_code = ExecuteTrajectory.Result.SUCCESSFUL
        result.final_error = [0.0] * len(handle.request.trajectory.joint_names)
        return result


def main() -> None:
    rclpy.init()
    node = Peer()
    executor = MultiThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
