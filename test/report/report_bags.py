"""Real rosbag2 (mcap) files of a short conveyor run with known figures, for the report tests.

``write_run_bag`` records what the conveyor demo records: 250 Hz joint states (effort = torque),
100 Hz tool poses, 10 Hz vision frames and belt states, the planner's ledger, the world's verdicts,
diagnostics and markers, serialized with the par4 typestore. The numbers are chosen so that the
summary is known exactly (``EXPECTED``):

- 10 objects o0..o9, the camera reports o_k from t = 1 + 1.5 k s (ideal camera: planner id = world
  id); the planner calls all 10 picked, cycle times 0.40 + 0.01 k s;
- the world places o0..o8 (true interception error k + 1 mm, verdict at 2.5 + 1.5 k s) and calls
  o9 passed (at 19 s): 9 of 10 placed (90 %), one disagreement (o9);
- active span 1 s (o0 first seen) to 19 s (last verdict) = 18 s, so 30 placed per minute;
- joint torques A sin(π t) with A = 40, 55, 70, 85 N·m, plus one −150 N·m sample on joint_4; the
  messages list the joints in reverse order (the reader must sort them by name).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from par4_planner.bags.typestore import par4_typestore

T0_NS = 1_000 * 10**9  # the run's start on the ROS clock
DURATION = 20.0  # [s] of joint states
JOINT_RATE = 250.0  # [Hz]
N_OBJECTS = 10
AMPLITUDES = (40.0, 55.0, 70.0, 85.0)  # [N m]
SPIKE = (3000, 3, -150.0)  # (sample index, joint index, torque [N m])

EXPECTED = {
    "camera_objects": 10,
    "seen": 10,
    "picked": 10,
    "placed": 9,
    "passed": 1,
    "placed_percent": 90.0,
    "active_span": 18.0,
    "placed_per_minute": 30.0,
    "cycle_mean": 0.445,
    "cycle_p50": 0.445,
    "cycle_p99": 0.40 + 0.01 * 0.99 * 9,
    "error_p50": 5e-3,
    "error_p99": (1 + 0.99 * 8) * 1e-3,
    "error_max": 9e-3,
    "peak": (40.0, 55.0, 70.0, 150.0),
    "disagreements": (("o9", "picked", "passed"),),
}

ALL_TOPICS = (
    "joint_states",
    "tcp_pose",
    "pick_events",
    "conveyor_sim/outcomes",
    "vision/objects",
    "conveyor/state",
    "/diagnostics",
    "robot_markers",
)


def ns(t: float) -> int:
    """ROS time [ns] of ``t`` seconds after the run start."""
    return T0_NS + round(t * 1e9)


class Factory:
    """Message constructors of the par4 typestore."""

    def __init__(self) -> None:
        self.store = par4_typestore()
        self.T = self.store.types

    def time(self, t: float | None) -> Any:
        if t is None:
            return self.T["builtin_interfaces/msg/Time"](sec=0, nanosec=0)
        n = ns(t)
        return self.T["builtin_interfaces/msg/Time"](sec=n // 10**9, nanosec=n % 10**9)

    def header(self, t: float) -> Any:
        return self.T["std_msgs/msg/Header"](stamp=self.time(t), frame_id="par4_base")

    def point(self, x: float, y: float, z: float) -> Any:
        return self.T["geometry_msgs/msg/Point"](x=x, y=y, z=z)

    def joint_state(self, t: float, effort: list[float]) -> Any:
        names = ["joint_4", "joint_3", "joint_2", "joint_1"]  # reversed on purpose
        q = [0.3 * math.sin(0.5 * t + j) for j in range(4)]
        return self.T["sensor_msgs/msg/JointState"](
            header=self.header(t),
            name=names,
            position=np.array(q[::-1]),
            velocity=np.zeros(4),
            effort=np.array(effort[::-1]),
        )

    def tcp_pose(self, t: float) -> Any:
        T = self.T
        pos = self.point(
            0.15 * math.sin(0.8 * t), 0.1 * math.cos(0.8 * t), -0.7 + 0.05 * abs(math.sin(1.6 * t))
        )
        pose = T["geometry_msgs/msg/Pose"](
            position=pos, orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
        )
        return T["geometry_msgs/msg/PoseStamped"](header=self.header(t), pose=pose)

    def pick_event(
        self,
        t: float,
        oid: str,
        name: str,
        *,
        cycle_time: float = math.nan,
        pick_t: float | None = None,
        reason: str = "",
    ) -> Any:
        code = {"picked": 0, "missed": 1, "rejected": 2, "aborted": 3, "detected": 4, "queued": 5}
        code["accepted"] = 6
        return self.T["par4_msgs/msg/PickEvent"](
            header=self.header(t),
            object_id=oid,
            outcome=code[name],
            outcome_name=name,
            reason=reason,
            detection_time=self.time(t),
            planned_pick_time=self.time(pick_t),
            actual_pick_time=self.time(pick_t),
            pick_position=self.point(0.0, 0.0, -0.8),
            interception_error=math.nan if pick_t is None else 1e-3,
            cycle_time=cycle_time,
        )

    def outcome(
        self,
        t: float,
        oid: str,
        name: str,
        *,
        grasp: tuple[float, float, float] | None = None,
        error: float = math.nan,
        release: tuple[float, float, float] | None = None,
    ) -> Any:
        nan3 = (math.nan,) * 3
        code = {"placed": 0, "dropped": 1, "passed": 2, "failed_grasp": 3}[name]
        return self.T["par4_msgs/msg/WorldOutcome"](
            header=self.header(t),
            object_id=oid,
            outcome=code,
            outcome_name=name,
            reason="" if name == "placed" else name,
            grasp_time=self.time(None if grasp is None else t - 0.5),
            grasp_position=self.point(*(grasp or nan3)),
            interception_error=error,
            velocity_error=math.nan if grasp is None else 0.01,
            release_position=self.point(*(release or nan3)),
        )

    def vision(self, t: float, ids: list[str]) -> Any:
        T = self.T
        objs = [
            T["par4_msgs/msg/TrackedObject"](
                id=i,
                class_name="box",
                stamp=self.time(t),
                position=self.point(-0.4 + 0.1 * (t % 3), 0.05, -0.8),
                yaw=0.0,
                velocity=T["geometry_msgs/msg/Vector3"](x=0.1, y=0.0, z=0.0),
                belt_position=0.1 * t,
                confidence=1.0,
            )
            for i in ids
        ]
        return T["par4_msgs/msg/TrackedObjectArray"](header=self.header(t), objects=objs)

    def conveyor(self, t: float) -> Any:
        T = self.T
        return T["par4_msgs/msg/ConveyorState"](
            header=self.header(t),
            position=0.1 * t,
            velocity=0.1,
            direction=T["geometry_msgs/msg/Vector3"](x=1.0, y=0.0, z=0.0),
            running=True,
        )

    def diagnostics(self, t: float) -> Any:
        T = self.T
        status = T["diagnostic_msgs/msg/DiagnosticStatus"](
            level=0, name="par4_driver: loop", message="ok", hardware_id="mock", values=[]
        )
        return T["diagnostic_msgs/msg/DiagnosticArray"](header=self.header(t), status=[status])

    def markers(self, t: float) -> Any:
        return self.T["visualization_msgs/msg/MarkerArray"](markers=[])


def run_messages(f: Factory) -> dict[str, list[tuple[float, Any]]]:
    """The messages of the reference run per topic, as (time [s], message)."""
    out: dict[str, list[tuple[float, Any]]] = {t: [] for t in ALL_TOPICS}
    n = int(DURATION * JOINT_RATE)
    for k in range(n):
        t = k / JOINT_RATE
        eff = [a * math.sin(math.pi * t) for a in AMPLITUDES]
        if k == SPIKE[0]:
            eff[SPIKE[1]] = SPIKE[2]
        out["joint_states"].append((t, f.joint_state(t, eff)))
    out["tcp_pose"] = [(k / 100, f.tcp_pose(k / 100)) for k in range(int(DURATION * 100))]
    for k in range(int(DURATION * 10)):
        t = k / 10
        visible = [f"o{i}" for i in range(N_OBJECTS) if 1 + 1.5 * i <= t + 1e-9 < 4 + 1.5 * i]
        out["vision/objects"].append((t, f.vision(t, visible)))
        out["conveyor/state"].append((t, f.conveyor(t)))
    for k in range(int(DURATION)):
        out["/diagnostics"].append((float(k), f.diagnostics(float(k))))
        out["robot_markers"].append((float(k), f.markers(float(k))))
    for i in range(N_OBJECTS):
        seen = 1 + 1.5 * i
        oid = f"o{i}"
        out["pick_events"] += [
            (seen, f.pick_event(seen, oid, "detected")),
            (seen + 0.01, f.pick_event(seen + 0.01, oid, "queued")),
            (seen + 0.1, f.pick_event(seen + 0.1, oid, "accepted")),
            (
                seen + 1.5,
                f.pick_event(
                    seen + 1.5, oid, "picked", cycle_time=0.40 + 0.01 * i, pick_t=seen + 1
                ),
            ),
        ]
        grasp = (-0.1 + 0.01 * i, 0.05, -0.8)
        if i < N_OBJECTS - 1:
            v = (
                2.5 + 1.5 * i,
                f.outcome(
                    2.5 + 1.5 * i,
                    oid,
                    "placed",
                    grasp=grasp,
                    error=(i + 1) * 1e-3,
                    release=(0.3, 0.2, -0.7),
                ),
            )
        else:
            v = (19.0, f.outcome(19.0, oid, "passed"))
        out["conveyor_sim/outcomes"].append(v)
    return out


def write_bag(
    path: Path, messages: dict[str, list[tuple[float, Any]]], store: Any | None = None
) -> Path:
    """Write ``messages`` (topic → (time [s], message)) into a rosbag2 mcap directory."""
    store = store or par4_typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}
        for topic, msgs in messages.items():
            if msgs:
                conns[topic] = w.add_connection(topic, msgs[0][1].__msgtype__, typestore=store)
        stream = sorted(
            ((t, topic, m) for topic, msgs in messages.items() for t, m in msgs),
            key=lambda x: x[0],
        )
        for t, topic, m in stream:
            w.write(conns[topic], ns(t) + 1000, store.serialize_cdr(m, m.__msgtype__))
    return path


def write_run_bag(path: Path, *, drop: Iterable[str] = ()) -> Path:
    """Write the reference run (``EXPECTED``) to ``path``, leaving out the topics in ``drop``."""
    f = Factory()
    msgs = run_messages(f)
    for topic in drop:
        msgs.pop(topic)
    return write_bag(path, msgs, f.store)
