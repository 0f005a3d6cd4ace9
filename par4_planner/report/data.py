"""Read a recorded run (a rosbag2 directory) into plain numpy arrays and records: ``load_run``.

Times are seconds from the run's start: the earliest message time in the bag, where a message's
time is its ``header.stamp`` (the time the stack gives the sample, on the ROS clock) or, for a
message without a header or with a zero stamp, the time it was recorded. Positions are metres in
``par4_base`` (the frame every par4 topic uses). Every topic is optional: a topic that is absent or
empty leaves its arrays empty (length 0) and the report says "no data on <topic>".
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rosbags.highlevel import AnyReader

from par4_driver.model.config import JOINT_NAMES
from par4_planner.bags.typestore import par4_typestore

from .errors import NotABagError

__all__ = [
    "EXPECTED_TOPICS",
    "PickRecord",
    "RunData",
    "WorldRecord",
    "load_run",
]

F64 = NDArray[np.float64]

# topic names as the stack publishes them (relative; a leading "/" in the bag is ignored)
JOINT_STATES = "joint_states"
TCP_POSE = "tcp_pose"
PICK_EVENTS = "pick_events"
OUTCOMES = "conveyor_sim/outcomes"
VISION = "vision/objects"
CONVEYOR = "conveyor/state"
DIAGNOSTICS = "diagnostics"
MARKERS = "robot_markers"
EXPECTED_TOPICS: tuple[str, ...] = (
    JOINT_STATES,
    TCP_POSE,
    PICK_EVENTS,
    OUTCOMES,
    VISION,
    CONVEYOR,
    DIAGNOSTICS,
    MARKERS,
)


@dataclass(frozen=True, slots=True)
class PickRecord:
    """One planner ledger event (par4_msgs/PickEvent) with times relative to the run start.

    Attributes:
        t: event time [s] from the run start (header.stamp).
        object_id: the planner's object id (TrackedObject.id).
        outcome: the PickEvent constant (PICKED = 0 ... ACCEPTED = 6).
        outcome_name: "picked" | "missed" | "rejected" | "aborted" | "detected" | "queued" |
            "accepted".
        reason: why (empty when picked).
        pick_position: planned interception point (x, y, z) [m], par4_base.
        actual_pick_time: when the grasp happened [s] from the run start (NaN if not picked).
        interception_error: the planner's |tool - object| at the grasp [m] (NaN if not picked).
        cycle_time: duration of the pick-and-place cycle [s] (NaN if not run).
    """

    t: float
    object_id: str
    outcome: int
    outcome_name: str
    reason: str
    pick_position: tuple[float, float, float]
    actual_pick_time: float
    interception_error: float
    cycle_time: float


@dataclass(frozen=True, slots=True)
class WorldRecord:
    """One verdict of the simulated world (par4_msgs/WorldOutcome), times from the run start.

    Attributes:
        t: verdict time [s] from the run start (header.stamp).
        object_id: the world's id (the first id the camera reported for the object).
        outcome: the WorldOutcome constant (PLACED = 0, DROPPED, PASSED, FAILED_GRASP = 3).
        outcome_name: "placed" | "dropped" | "passed" | "failed_grasp".
        reason: why (empty when placed).
        grasp_time: when the vacuum closed on it [s] from the run start (NaN if never).
        grasp_position: true object position at the grasp (x, y, z) [m], par4_base.
        interception_error: true |tool - object| at the grasp [m] (NaN if never grasped).
        velocity_error: true |tool velocity - object velocity| at the grasp [m/s] (NaN if never).
        release_position: where the tool released it (x, y, z) [m], par4_base (NaN if never).
    """

    t: float
    object_id: str
    outcome: int
    outcome_name: str
    reason: str
    grasp_time: float
    grasp_position: tuple[float, float, float]
    interception_error: float
    velocity_error: float
    release_position: tuple[float, float, float]


def _empty(*shape: int) -> F64:
    return np.zeros((0, *shape) if shape else (0,), dtype=np.float64)


@dataclass(frozen=True, slots=True)
class RunData:
    """Everything a run report needs from one bag, as numpy arrays and records.

    Attributes:
        path: the bag read.
        start_ns: the run's start [ns] on the ROS clock (the earliest message time).
        duration: from the first to the last message [s].
        topic_counts: message count per topic in the bag (names without a leading "/").
        joint_names: the joint order of the joint arrays (par4's ``JOINT_NAMES``).
        joint_t: joint_states times [s], shape (n,).
        joint_position: joint angles [rad], shape (n, 4) (NaN where a message lacked them).
        joint_velocity: joint speeds [rad/s], shape (n, 4).
        joint_effort: motor torque at the arm [N·m], shape (n, 4).
        tcp_t: tcp_pose times [s], shape (m,).
        tcp_position: tool point [m] in par4_base, shape (m, 3).
        pick_events: the planner's ledger, in time order.
        outcomes: the world's verdicts, in time order.
        vision_t: vision frame times (capture stamps) [s], shape (k,).
        vision_first_seen: camera id → time [s] of the first frame that reported it.
        conveyor_t: conveyor/state times [s], shape (c,).
        conveyor_position: belt travel [m], shape (c,).
        conveyor_velocity: belt speed [m/s], shape (c,).
        diagnostics_worst: diagnostic status name → worst level seen (0 OK, 1 WARN, 2 ERROR,
            3 STALE).
    """

    path: Path
    start_ns: int = 0
    duration: float = 0.0
    topic_counts: dict[str, int] = field(default_factory=dict)
    joint_names: tuple[str, ...] = JOINT_NAMES
    joint_t: F64 = field(default_factory=_empty)
    joint_position: F64 = field(default_factory=lambda: _empty(4))
    joint_velocity: F64 = field(default_factory=lambda: _empty(4))
    joint_effort: F64 = field(default_factory=lambda: _empty(4))
    tcp_t: F64 = field(default_factory=_empty)
    tcp_position: F64 = field(default_factory=lambda: _empty(3))
    pick_events: list[PickRecord] = field(default_factory=list)
    outcomes: list[WorldRecord] = field(default_factory=list)
    vision_t: F64 = field(default_factory=_empty)
    vision_first_seen: dict[str, float] = field(default_factory=dict)
    conveyor_t: F64 = field(default_factory=_empty)
    conveyor_position: F64 = field(default_factory=_empty)
    conveyor_velocity: F64 = field(default_factory=_empty)
    diagnostics_worst: dict[str, int] = field(default_factory=dict)

    def has(self, topic: str) -> bool:
        """Return whether the bag holds at least one message on ``topic``."""
        return self.topic_counts.get(topic.lstrip("/"), 0) > 0

    @property
    def missing(self) -> list[str]:
        """The expected topics with no message in the bag."""
        return [t for t in EXPECTED_TOPICS if not self.has(t)]


def _stamp_ns(msg: Any, log_ns: int) -> int:
    header = getattr(msg, "header", None)
    if header is not None:
        ns = int(header.stamp.sec) * 10**9 + int(header.stamp.nanosec)
        if ns > 0:
            return ns
    return log_ns


def _time_ns(stamp: Any) -> int:
    return int(stamp.sec) * 10**9 + int(stamp.nanosec)


def _point(p: Any) -> tuple[float, float, float]:
    return (float(p.x), float(p.y), float(p.z))


def _row(values: Iterable[float], names: list[str]) -> list[float]:
    """Values reordered to ``JOINT_NAMES`` (by name when the message names its joints)."""
    vals = [float(v) for v in values]
    if not vals:
        return [math.nan] * len(JOINT_NAMES)
    if names and len(names) == len(vals):
        by_name = dict(zip(names, vals, strict=True))
        return [by_name.get(n, math.nan) for n in JOINT_NAMES]
    return (vals + [math.nan] * len(JOINT_NAMES))[: len(JOINT_NAMES)]


def _open(path: Path) -> AnyReader:
    if not path.exists():
        raise NotABagError(f"{path}: no such file or directory (expected a rosbag2 directory)")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise NotABagError(f"{path} is not a rosbag2 directory: it has no metadata.yaml")
    try:
        reader = AnyReader([path], default_typestore=par4_typestore())
        reader.open()
    except Exception as err:  # rosbags raises several types (AnyReaderError, ReaderError, ...)
        raise NotABagError(f"{path} is not a readable rosbag2 bag: {err}") from err
    return reader


def load_run(bag_dir: str | Path) -> RunData:
    """Read a recorded run into a ``RunData``.

    Args:
        bag_dir: a rosbag2 directory (``metadata.yaml`` + mcap or sqlite3 storage).

    Raises:
        NotABagError: the path does not exist or is not a readable rosbag2 bag.
    """
    path = Path(bag_dir)
    reader = _open(path)
    try:
        return _read(path, reader)
    finally:
        reader.close()


def _read(path: Path, reader: AnyReader) -> RunData:
    counts: dict[str, int] = {}
    for conn in reader.connections:
        name = conn.topic.lstrip("/")
        counts[name] = counts.get(name, 0) + conn.msgcount
    wanted = [c for c in reader.connections if c.topic.lstrip("/") in EXPECTED_TOPICS]

    joint_t: list[int] = []
    joint_rows: list[tuple[list[float], list[float], list[float]]] = []
    tcp_t: list[int] = []
    tcp_xyz: list[tuple[float, float, float]] = []
    picks: list[tuple[int, Any]] = []
    verdicts: list[tuple[int, Any]] = []
    vision_t: list[int] = []
    first_seen: dict[str, int] = {}
    belt: list[tuple[int, float, float]] = []
    worst: dict[str, int] = {}
    all_t: list[int] = []

    for conn, log_ns, raw in reader.messages(connections=wanted):
        topic = conn.topic.lstrip("/")
        msg: Any = reader.deserialize(raw, conn.msgtype)
        ns = _stamp_ns(msg, log_ns)
        all_t.append(ns)
        if topic == JOINT_STATES:
            names = list(msg.name)
            joint_t.append(ns)
            joint_rows.append(
                (_row(msg.position, names), _row(msg.velocity, names), _row(msg.effort, names))
            )
        elif topic == TCP_POSE:
            tcp_t.append(ns)
            tcp_xyz.append(_point(msg.pose.position))
        elif topic == PICK_EVENTS:
            picks.append((ns, msg))
        elif topic == OUTCOMES:
            verdicts.append((ns, msg))
        elif topic == VISION:
            vision_t.append(ns)
            for obj in msg.objects:
                first_seen.setdefault(str(obj.id), ns)
        elif topic == CONVEYOR:
            belt.append((ns, float(msg.position), float(msg.velocity)))
        elif topic == DIAGNOSTICS:
            for st in msg.status:
                level = int(st.level)
                worst[str(st.name)] = max(worst.get(str(st.name), 0), level)

    start = min(all_t) if all_t else int(reader.start_time or 0)
    end = max(all_t) if all_t else start

    def rel(ns: int) -> float:
        return (ns - start) * 1e-9

    def rel_stamp(stamp: Any) -> float:
        ns = _time_ns(stamp)
        return rel(ns) if ns > 0 else math.nan

    def secs(values: list[int]) -> F64:
        return (np.asarray(values, dtype=np.int64) - start).astype(np.float64) * 1e-9

    order = np.argsort(np.asarray(joint_t, dtype=np.int64), kind="stable")
    rows = [joint_rows[i] for i in order]
    tcp_order = np.argsort(np.asarray(tcp_t, dtype=np.int64), kind="stable")
    pick_records = [
        PickRecord(
            t=rel(ns),
            object_id=str(m.object_id),
            outcome=int(m.outcome),
            outcome_name=str(m.outcome_name),
            reason=str(m.reason),
            pick_position=_point(m.pick_position),
            actual_pick_time=rel_stamp(m.actual_pick_time),
            interception_error=float(m.interception_error),
            cycle_time=float(m.cycle_time),
        )
        for ns, m in sorted(picks, key=lambda p: p[0])
    ]
    world_records = [
        WorldRecord(
            t=rel(ns),
            object_id=str(m.object_id),
            outcome=int(m.outcome),
            outcome_name=str(m.outcome_name),
            reason=str(m.reason),
            grasp_time=rel_stamp(m.grasp_time),
            grasp_position=_point(m.grasp_position),
            interception_error=float(m.interception_error),
            velocity_error=float(m.velocity_error),
            release_position=_point(m.release_position),
        )
        for ns, m in sorted(verdicts, key=lambda p: p[0])
    ]
    belt.sort()
    return RunData(
        path=path,
        start_ns=start,
        duration=(end - start) * 1e-9,
        topic_counts=counts,
        joint_t=secs(joint_t)[order],
        joint_position=np.asarray([r[0] for r in rows], dtype=np.float64).reshape(-1, 4),
        joint_velocity=np.asarray([r[1] for r in rows], dtype=np.float64).reshape(-1, 4),
        joint_effort=np.asarray([r[2] for r in rows], dtype=np.float64).reshape(-1, 4),
        tcp_t=secs(tcp_t)[tcp_order],
        tcp_position=np.asarray(tcp_xyz, dtype=np.float64).reshape(-1, 3)[tcp_order],
        pick_events=pick_records,
        outcomes=world_records,
        vision_t=secs(vision_t),
        vision_first_seen={k: rel(v) for k, v in first_seen.items()},
        conveyor_t=secs([b[0] for b in belt]),
        conveyor_position=np.asarray([b[1] for b in belt], dtype=np.float64),
        conveyor_velocity=np.asarray([b[2] for b in belt], dtype=np.float64),
        diagnostics_worst=worst,
    )
