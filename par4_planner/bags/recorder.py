"""Write messages, as the CDR bytes they arrived in, into a rosbag2 directory (ROS-free).

The ``record`` executable (``par4_planner.ros.record``) subscribes the topics raw and hands every
message to a ``BagRecorder``: no message is ever deserialised or re-serialised. Each topic's
type definition comes from the typestore (par4_msgs from the installed ``.msg`` files, the
rest from rosbags' ROS 2 Jazzy store), and the publishers' QoS profiles are kept in the
metadata (``offered_qos_profiles``) so that a player can offer the same (transient local for
``pick_events``, ``conveyor_sim/outcomes`` and ``conveyor_sim/truth``).

An mcap bag is flushed to disk about once per ``flush_period``: its pending chunk is closed and
written, so a recorder killed without a chance to close the bag (SIGKILL, power loss) leaves a
file whose complete chunks the ``replay`` tool still plays; a closed bag has its summary and
``metadata.yaml``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.typesys.store import Typestore

from par4_planner.bags.errors import BagWriteError
from par4_planner.bags.typestore import par4_typestore

__all__ = [
    "DEFAULT_RECORD_TOPICS",
    "BagRecorder",
    "Storage",
    "TopicStats",
    "copy_bag",
    "normalise_topic",
]

#: What ``record`` records without ``--topics``.
DEFAULT_RECORD_TOPICS = (
    "/vision/objects",
    "/conveyor/state",
    "/joint_states",
    "/tcp_pose",
    "/robot_markers",
    "/pick_events",
    "/conveyor_sim/outcomes",
    "/conveyor_sim/truth",
    "/diagnostics",
)


class Storage(str, Enum):
    """rosbag2 storage plugins rosbags writes."""

    MCAP = "mcap"
    SQLITE3 = "sqlite3"


_PLUGINS = {Storage.MCAP: StoragePlugin.MCAP, Storage.SQLITE3: StoragePlugin.SQLITE3}


def normalise_topic(name: str) -> str:
    """``vision/objects`` → ``/vision/objects`` (rosbag2 stores fully qualified names).

    Raises:
        ValueError: an empty name, or one with spaces.
    """
    name = name.strip()
    if not name or name == "/" or any(c.isspace() for c in name):
        raise ValueError(f"topic {name!r}: not a topic name")
    return name if name.startswith("/") else "/" + name


@dataclass(slots=True)
class TopicStats:
    """What was written on one topic: messages and payload bytes."""

    msgtype: str
    messages: int = 0
    bytes: int = 0


@dataclass(slots=True)
class BagRecorder:
    """A rosbag2 directory being written: add topics, write messages, close.

    Args:
        output: the bag directory to create (must not exist).
        storage: mcap (default) or sqlite3.
        typestore: where type definitions come from (default: Jazzy + par4_msgs).
        flush_period: an mcap bag's pending chunk is written at least this often [s].
    """

    output: Path
    storage: Storage = Storage.MCAP
    typestore: Typestore | None = None
    flush_period: float = 1.0
    topics: dict[str, TopicStats] = field(default_factory=dict)
    _writer: Writer | None = None
    _connections: dict[str, Connection] = field(default_factory=dict)
    _last_flush: float = 0.0

    def open(self) -> None:
        """Create the bag directory and its storage file.

        Raises:
            BagWriteError: the output exists or cannot be created.
        """
        if self.typestore is None:
            self.typestore = par4_typestore()
        self.output = Path(self.output)
        if self.output.exists():
            raise BagWriteError(f"output {self.output} exists already: choose another -o DIR")
        writer = Writer(self.output, version=9, storage_plugin=_PLUGINS[Storage(self.storage)])
        try:
            writer.open()
        except (WriterError, OSError) as err:
            raise BagWriteError(f"output {self.output}: cannot create the bag: {err}") from err
        writer.set_custom_data("par4.recorder", "par4 record (rosbags)")
        self._writer = writer
        self._last_flush = time.monotonic()

    def knows(self, msgtype: str) -> bool:
        """Whether the typestore has a definition of ``msgtype`` (``pkg/msg/Name``)."""
        return self.typestore is not None and msgtype in self.typestore.fielddefs

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Qos] = ()) -> None:
        """Start a topic of type ``msgtype`` whose publishers offer the profiles ``qos``.

        Raises:
            BagWriteError: the bag is not open, the topic is there already, or the type has no
                definition in the typestore.
        """
        if self._writer is None:
            raise BagWriteError(f"{self.output}: the bag is not open")
        if topic in self._connections:
            raise BagWriteError(f"{self.output}: topic {topic} is recorded already")
        if not self.knows(msgtype):
            raise BagWriteError(
                f"topic {topic}: type {msgtype} has no definition in the typestore "
                "(ROS 2 Jazzy + par4_msgs): not recorded"
            )
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self.typestore, offered_qos_profiles=list(qos)
        )
        self.topics[topic] = TopicStats(msgtype)

    def write(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """Write one message: its CDR bytes as received, at ``log_time_ns`` [ns, ROS clock]."""
        if self._writer is None:
            raise BagWriteError(f"{self.output}: the bag is not open (closed already?)")
        self._writer.write(self._connections[topic], log_time_ns, data)
        stats = self.topics[topic]
        stats.messages += 1
        stats.bytes += len(data)
        now = time.monotonic()
        if now - self._last_flush >= self.flush_period:
            self.flush()

    def flush(self) -> None:
        """Write what is pending to disk (an mcap bag: close the pending chunk)."""
        self._last_flush = time.monotonic()
        storage = None if self._writer is None else self._writer.storage
        close_chunk = getattr(storage, "close_chunk", None)
        chunk = getattr(storage, "chunk", None)
        if close_chunk is not None and chunk is not None and chunk.bio.tell():
            close_chunk()
            storage.bio.flush()  # type: ignore[union-attr]

    @property
    def messages(self) -> int:
        """Messages written so far, all topics."""
        return sum(s.messages for s in self.topics.values())

    @property
    def payload_bytes(self) -> int:
        """Message bytes written so far, all topics."""
        return sum(s.bytes for s in self.topics.values())

    def disk_bytes(self) -> int:
        """Size of the bag directory's files on disk [bytes]."""
        if not self.output.is_dir():
            return 0
        return sum(p.stat().st_size for p in self.output.iterdir() if p.is_file())

    def progress(self, elapsed: float) -> str:
        """One line: elapsed time [s], messages and size, then messages per topic."""
        per_topic = ", ".join(f"{t} {s.messages}" for t, s in self.topics.items()) or "nothing yet"
        return (
            f"record: {elapsed:.1f} s, {self.messages} messages, "
            f"{self.disk_bytes() / 1e6:.2f} MB on disk: {per_topic}"
        )

    def close(self) -> None:
        """Finish the bag: summary, index and ``metadata.yaml``. Idempotent."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.close()


def copy_bag(src: Path, dst: Path, *, start_ns: int = 0, storage: Storage = Storage.MCAP) -> int:
    """Copy the messages of bag ``src`` logged at or after ``start_ns`` [ns] into a new bag
    ``dst``, with the same topics, type definitions and offered QoS; return how many.

    Raises:
        BagReadError: ``src`` cannot be read.
        BagWriteError: ``dst`` exists or cannot be written.
    """
    from par4_planner.bags.reader import read_bag  # the reader imports this module's names

    bag = read_bag(src)
    assert bag.typestore is not None
    if Path(dst).exists():
        raise BagWriteError(f"output {dst} exists already")
    writer = Writer(dst, version=9, storage_plugin=_PLUGINS[Storage(storage)])
    writer.open()
    conns = {
        name: writer.add_connection(
            name,
            t.msgtype,
            msgdef=t.msgdef,
            rihs01=bag.typestore.hash_rihs01(t.msgtype),
            offered_qos_profiles=list(t.offered_qos),
        )
        for name, t in bag.topics.items()
    }
    n = 0
    for m in bag.messages:
        if m.log_time >= start_ns:
            writer.write(conns[m.topic], m.log_time, m.data)
            n += 1
    writer.close()
    return n
