"""Rewrite recorded messages for a replay (ROS-free): shift every stamp, suffix object ids, move
belt positions on.

A replay into a running stack (not on sim time) shifts every ``builtin_interfaces/Time`` in a
message by one constant: header stamps and the stamps inside (TrackedObject capture stamps,
ConveyorState and ObjectTruth header stamps), so the time between a capture and now, which the
planner's latency compensation adds belt travel for, stays what it was. A zero stamp means "none"
or "now" in par4_msgs and stays zero. A loop suffixes the object ids (a new loop's objects are
new objects) and adds the belt travel of the loops before to every belt position (the belt
keeps running forward: the planner never sees it jump back).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from rosbags.typesys.store import Typestore

__all__ = ["BELT_FIELDS", "ID_FIELDS", "Rewrite", "rewrite_cdr", "rewrite_message", "stamp_ns"]

TIME = "builtin_interfaces/msg/Time"
#: string fields holding an object id, by type
ID_FIELDS = {
    "par4_msgs/msg/TrackedObject": ("id",),
    "par4_msgs/msg/ObjectTruth": ("object_id",),
    "par4_msgs/msg/PickEvent": ("object_id",),
    "par4_msgs/msg/WorldOutcome": ("object_id",),
}
#: float fields holding a belt position [m] (encoder units), by type
BELT_FIELDS = {
    "par4_msgs/msg/TrackedObject": ("belt_position",),
    "par4_msgs/msg/ConveyorState": ("position",),
    "par4_msgs/msg/ObjectTruth": ("belt_position", "belt_travel"),
}


@dataclass(frozen=True, slots=True)
class Rewrite:
    """What a replay changes in a message.

    Attributes:
        stamp_shift_ns: added to every non-zero ``builtin_interfaces/Time`` [ns].
        id_suffix: appended to every object id ("" = none).
        belt_offset: added to every belt position [m] (NaN stays NaN).
    """

    stamp_shift_ns: int = 0
    id_suffix: str = ""
    belt_offset: float = 0.0

    @property
    def identity(self) -> bool:
        """Nothing to change."""
        return not self.stamp_shift_ns and not self.id_suffix and not self.belt_offset


def stamp_ns(stamp: object) -> int:
    """A ``builtin_interfaces/Time`` as integer nanoseconds."""
    return int(stamp.sec) * 10**9 + int(stamp.nanosec)  # type: ignore[attr-defined]


def rewrite_message(msg: object, rw: Rewrite) -> object:
    """``msg`` (a rosbags message) with ``rw`` applied, recursively; ``msg`` is not changed."""
    msgtype = getattr(msg, "__msgtype__", None)
    if msgtype is None:
        return msg
    if msgtype == TIME:
        ns = stamp_ns(msg)
        if ns == 0 or rw.stamp_shift_ns == 0:
            return msg
        ns = max(ns + rw.stamp_shift_ns, 1)
        return dataclasses.replace(msg, sec=ns // 10**9, nanosec=ns % 10**9)  # type: ignore[type-var]
    changes: dict[str, object] = {}
    for f in dataclasses.fields(msg):  # type: ignore[arg-type]
        value = getattr(msg, f.name)
        if f.name in ID_FIELDS.get(msgtype, ()) and rw.id_suffix and value:
            changes[f.name] = value + rw.id_suffix
        elif f.name in BELT_FIELDS.get(msgtype, ()) and rw.belt_offset:
            changes[f.name] = value + rw.belt_offset if math.isfinite(value) else value
        elif hasattr(value, "__msgtype__"):
            new = rewrite_message(value, rw)
            if new is not value:
                changes[f.name] = new
        elif isinstance(value, list) and value and hasattr(value[0], "__msgtype__"):
            changes[f.name] = [rewrite_message(v, rw) for v in value]
    return dataclasses.replace(msg, **changes) if changes else msg  # type: ignore[type-var]


def rewrite_cdr(store: Typestore, msgtype: str, data: bytes, rw: Rewrite) -> bytes:
    """The CDR bytes of a ``msgtype`` message with ``rw`` applied (``data`` itself when nothing
    changes)."""
    if rw.identity:
        return data
    msg = store.deserialize_cdr(data, msgtype)
    return bytes(store.serialize_cdr(rewrite_message(msg, rw), msgtype))
