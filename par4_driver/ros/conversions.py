"""Message ↔ model conversions for the par4_driver nodes (the only place that knows both)."""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import PoseStamped, Quaternion
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from par4_driver.control.execution import (
    GoalRejected,
    JointTrajectoryPlan,
    ResultCode,
    plan_from_points,
)
from par4_driver.control.validation import GoalBounds
from par4_driver.model.config import JOINT_NAMES
from par4_driver.model.limits import JointLimitSet

__all__ = [
    "duration_to_seconds",
    "plan_from_msg",
    "point_msg",
    "pose_stamped",
    "seconds_to_duration",
    "time_to_seconds",
    "yaw_quaternion",
]


def duration_to_seconds(d: Duration) -> float:
    return d.sec + d.nanosec * 1e-9


def seconds_to_duration(s: float) -> Duration:
    ns = round(s * 1e9)
    return Duration(sec=ns // 10**9, nanosec=ns % 10**9)


def time_to_seconds(t: Time) -> float:
    return t.sec + t.nanosec * 1e-9


def seconds_to_time(s: float) -> Time:
    """A ROS time [s since the epoch] as builtin_interfaces/Time (negative: zero)."""
    ns = max(round(s * 1e9), 0)
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def yaw_quaternion(yaw: float) -> Quaternion:
    """Rotation about +z by ``yaw`` [rad]."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def pose_stamped(stamp: Time, frame: str, X: np.ndarray, tool_yaw: float) -> PoseStamped:
    """TCP pose: position of D [m] and the tool yaw as a quaternion, in ``frame``."""
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in X[:3])
    msg.pose.orientation = yaw_quaternion(tool_yaw)
    return msg


def plan_from_msg(
    traj: JointTrajectory,
    limits: JointLimitSet,
    *,
    outputs=(),
    known_outputs=(),
    names: tuple[str, ...] = JOINT_NAMES,
    bounds: GoalBounds | None = None,
) -> JointTrajectoryPlan:
    """Validate a JointTrajectory (+ timed outputs) into a plan; raises ``GoalRejected``.

    The size caps are checked before the points are converted (a hostile goal costs nothing).
    """
    pts = traj.points
    bounds = bounds if bounds is not None else GoalBounds()
    if len(pts) > bounds.max_points:
        raise GoalRejected(
            ResultCode.INVALID_GOAL,
            f"{len(pts)} points: a goal has at most max_points = {bounds.max_points} (driver "
            "parameter); split the motion into goals queued back to back",
        )
    return plan_from_points(
        list(traj.joint_names),
        [duration_to_seconds(p.time_from_start) for p in pts],
        [list(p.positions) for p in pts],
        [list(p.velocities) for p in pts],
        [list(p.accelerations) for p in pts],
        [list(p.effort) for p in pts],
        limits,
        outputs=[(duration_to_seconds(o.time_from_start), o.name, o.value) for o in outputs],
        known_outputs=tuple(known_outputs),
        names=names,
        max_points=bounds.max_points,
        max_duration=bounds.max_duration,
    )


def point_msg(
    q: np.ndarray,
    qd: np.ndarray | None = None,
    qdd: np.ndarray | None = None,
    effort: np.ndarray | None = None,
    t: float = 0.0,
) -> JointTrajectoryPoint:
    p = JointTrajectoryPoint()
    p.positions = [float(v) for v in q]
    if qd is not None:
        p.velocities = [float(v) for v in qd]
    if qdd is not None:
        p.accelerations = [float(v) for v in qdd]
    if effort is not None:
        p.effort = [float(v) for v in effort]
    p.time_from_start = seconds_to_duration(t)
    return p
