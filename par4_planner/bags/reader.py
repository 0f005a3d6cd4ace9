"""Read a rosbag2 bag from anywhere, with the types it defines itself (ROS-free).

``read_bag`` reads a bag directory (``metadata.yaml`` + mcap or sqlite3 storage), or a bare
``.mcap`` file, with ``rosbags``: the topics with their types, message definitions and offered
QoS, and the messages of the chosen topics in log-time order. The message types are built from
the bag's own definitions (a bag recorded elsewhere, with other versions of the types, is read
with its own), and ``compatible`` compares each with the installed one.

A bag that was not closed (the recorder was killed: no ``metadata.yaml``, no mcap summary) or
whose file is truncated or corrupt is read as far as it goes: the mcap file is scanned record by
record (``salvage_mcap``) and every complete chunk is kept. ``BagContents.problems`` says what
was wrong and what could be read, naming the file.
"""

from __future__ import annotations

import itertools
import sqlite3
import struct
from collections.abc import Collection
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any, BinaryIO

from rosbags.interfaces import MessageDefinitionFormat, Qos
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.rosbag2.metadata import parse_qos
from rosbags.rosbag2.storage_mcap import decompress
from rosbags.typesys import (
    Stores,
    TypesysError,
    get_types_from_idl,
    get_types_from_msg,
    get_typestore,
)
from rosbags.typesys.store import Typestore

from par4_planner.bags.errors import BagReadError
from par4_planner.bags.typestore import par4_typestore

__all__ = ["BagContents", "BagMessage", "BagTopic", "read_bag", "salvage_mcap"]

MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True, slots=True)
class BagTopic:
    """One topic of a bag.

    Attributes:
        name: fully qualified topic name.
        msgtype: ``pkg/msg/Name``.
        msgdef: the type's definition as stored in the bag ("" = none).
        idl: the definition is IDL (else ``.msg`` text).
        offered_qos: the QoS profiles its publishers offered when it was recorded.
        count: messages of it that were read.
    """

    name: str
    msgtype: str
    msgdef: str
    idl: bool
    offered_qos: tuple[Qos, ...]
    count: int


@dataclass(frozen=True, slots=True)
class BagMessage:
    """One recorded message: receive time [ns, recording clock], topic, CDR bytes."""

    log_time: int
    topic: str
    data: bytes


@dataclass(slots=True)
class BagContents:
    """What could be read of a bag.

    Attributes:
        path: the bag (directory or file).
        topics: every topic in the bag, by name.
        messages: the messages of the chosen topics, in log-time order.
        typestore: ROS 2 Jazzy types plus every type the bag defines.
        problems: what was wrong (truncation, corruption, order), each naming the file.
        reordered: messages that were stored out of log-time order (now sorted).
    """

    path: Path
    topics: dict[str, BagTopic] = field(default_factory=dict)
    messages: list[BagMessage] = field(default_factory=list)
    typestore: Typestore | None = None
    problems: list[str] = field(default_factory=list)
    reordered: int = 0

    def compatible(self, msgtype: str, installed: Typestore | None = None) -> str | None:
        """None if ``msgtype`` as the bag defines it is the installed one (same RIHS01 hash) or
        the installed typestore does not know it; else why not."""
        installed = installed or par4_typestore()
        assert self.typestore is not None
        if msgtype not in self.typestore.fielddefs:
            return f"type {msgtype} has no definition in the bag"
        if msgtype not in installed.fielddefs:
            return None
        if self.typestore.hash_rihs01(msgtype) != installed.hash_rihs01(msgtype):
            return f"the bag's definition of {msgtype} differs from the installed one"
        return None


def read_bag(path: Path | str, topics: Collection[str] | None = None) -> BagContents:
    """Read the bag at ``path``; keep the messages of ``topics`` (None = all).

    Raises:
        BagReadError: nothing could be read: no such path, no storage file, an unreadable
            sqlite3 file (the message names the file and why).
    """
    path = Path(path)
    if not path.exists():
        raise BagReadError(f"{path}: no such bag (directory or .mcap file)")
    out = BagContents(path)
    mcaps = [path] if path.is_file() else sorted(path.glob("*.mcap"))
    if path.is_file() and path.suffix != ".mcap":
        raise BagReadError(f"{path}: not a bag directory or an .mcap file")
    if path.is_dir() and not (path / "metadata.yaml").exists():
        if not mcaps:
            raise BagReadError(f"{path}: no metadata.yaml and no .mcap file: not a bag")
        out.problems.append(
            f"{path / 'metadata.yaml'} is missing (the recorder did not close the bag): "
            "the mcap file is scanned for what it holds"
        )
        _salvage_all(out, mcaps, topics)
    elif path.is_file():
        _salvage_all(out, mcaps, topics)
    else:
        try:
            _read_rosbags(out, topics)
        except (ReaderError, OSError, EOFError, struct.error, sqlite3.Error, ValueError) as err:
            if not mcaps:
                raise BagReadError(f"{path}: cannot be read: {err}") from err
            out.topics.clear()
            out.messages.clear()
            out.problems.append(f"{path}: not a complete bag ({err}): the mcap file is scanned")
            _salvage_all(out, mcaps, topics)
    _sort(out)
    out.typestore = _bag_typestore(out)
    return out


def _read_rosbags(out: BagContents, topics: Collection[str] | None) -> None:
    with Reader(out.path) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        counts: dict[str, int] = {}
        for conn, t, raw in reader.messages(connections=conns):
            out.messages.append(BagMessage(t, conn.topic, bytes(raw)))
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
        for c in reader.connections:
            if c.topic in out.topics:
                continue
            ext = c.ext
            out.topics[c.topic] = BagTopic(
                c.topic,
                c.msgtype,
                c.msgdef.data,
                c.msgdef.format is MessageDefinitionFormat.IDL,
                tuple(getattr(ext, "offered_qos_profiles", ())),
                counts.get(c.topic, c.msgcount),
            )


def _salvage_all(out: BagContents, files: list[Path], topics: Collection[str] | None) -> None:
    for f in files:
        topic_map, messages, problem = salvage_mcap(f, topics)
        out.messages += messages
        for name, topic in topic_map.items():
            out.topics.setdefault(name, topic)
        if problem:
            span = ""
            if messages:
                t0, t1 = messages[0].log_time, max(m.log_time for m in messages)
                span = f" covering {(t1 - t0) * 1e-9:.1f} s"
            out.problems.append(f"{f}: {problem}; {len(messages)} messages could be read{span}")


def _sort(out: BagContents) -> None:
    times = [m.log_time for m in out.messages]
    out.reordered = sum(1 for a, b in itertools.pairwise(times) if b < a)
    if out.reordered:
        out.messages.sort(key=lambda m: m.log_time)  # stable: equal times keep file order
        out.problems.append(
            f"{out.path}: {out.reordered} messages were stored out of log-time order: "
            "they are played in log-time order"
        )


def _bag_typestore(out: BagContents) -> Typestore:
    """Jazzy types plus the bag's own definitions of the types Jazzy does not have."""
    store = get_typestore(Stores.ROS2_JAZZY)
    for topic in out.topics.values():
        if not topic.msgdef or topic.msgtype in store.fielddefs:
            continue
        try:
            if topic.idl:
                types: dict[str, Any] = {}
                sep = "=" * 80 + "\n"
                for part in topic.msgdef.split(sep)[1:] or [topic.msgdef]:
                    types.update(get_types_from_idl(part.split("\n", 1)[-1]))
            else:
                types = get_types_from_msg(topic.msgdef, topic.msgtype)
            store.register({k: v for k, v in types.items() if k not in store.fielddefs})
        except (TypesysError, ValueError, KeyError) as err:
            out.problems.append(
                f"{out.path}: topic {topic.name}: the definition of {topic.msgtype} cannot be "
                f"parsed ({err})"
            )
    return store


# ---- mcap, record by record ---------------------------------------------------------------------


class _TruncatedError(Exception):
    """The file ends inside a record."""


def _take(bio: BinaryIO, n: int) -> bytes:
    data = bio.read(n)
    if len(data) != n:
        raise _TruncatedError
    return data


def _u(bio: BinaryIO, fmt: str) -> int:
    return int(struct.unpack("<" + fmt, _take(bio, struct.calcsize(fmt)))[0])


def _string(bio: BinaryIO) -> str:
    return _take(bio, _u(bio, "I")).decode()


def salvage_mcap(
    path: Path, topics: Collection[str] | None = None
) -> tuple[dict[str, BagTopic], list[BagMessage], str]:
    """Scan an mcap file record by record: its topics, the messages of ``topics`` (None = all)
    in file order, and what went wrong ("" when the file is complete).

    Stops at the end of the data section, at a truncated record, or at one that cannot be
    decoded; records read before are kept.
    """
    schemas: dict[int, tuple[str, str, str]] = {}  # id -> (name, encoding, data)
    channels: dict[int, tuple[str, int, list[Qos]]] = {}  # id -> (topic, schema, qos)
    messages: list[BagMessage] = []
    counts: dict[int, int] = {}
    problem = ""
    try:
        data = path.read_bytes()
    except OSError as err:
        return {}, [], f"cannot be read: {err.strerror}"
    if not data.startswith(MCAP_MAGIC):
        return {}, [], "not an mcap file (no mcap magic at its start)"

    def records(bio: BinaryIO, end: int, nested: bool) -> str:
        while bio.tell() < end:
            start = bio.tell()
            try:
                op = _take(bio, 1)[0]
                size = _u(bio, "Q")
                if bio.tell() + size > end:
                    return f"truncated at byte {start} (a record of {size} bytes)"
                body = BytesIO(_take(bio, size))
                if op == 0x03:
                    sid = _u(body, "H")
                    schemas[sid] = (_string(body), _string(body), _string(body))
                elif op == 0x04:
                    cid, sid = _u(body, "H"), _u(body, "H")
                    topic, _encoding = _string(body), _string(body)
                    meta_end = _u(body, "I") + body.tell()
                    qos: list[Qos] = []
                    while body.tell() < meta_end:
                        key, value = _string(body), _string(body)
                        if key == "offered_qos_profiles":
                            qos = parse_qos(value)
                    channels[cid] = (topic, sid, qos)
                elif op == 0x05:
                    cid, _seq, log_time, _pub = (
                        _u(body, "H"),
                        _u(body, "I"),
                        _u(body, "Q"),
                        _u(body, "Q"),
                    )
                    if cid not in channels:
                        return f"message of unknown channel {cid} at byte {start}: corrupt"
                    counts[cid] = counts.get(cid, 0) + 1
                    if topics is None or channels[cid][0] in topics:
                        messages.append(BagMessage(log_time, channels[cid][0], body.read()))
                elif op == 0x06 and not nested:
                    _t0, _t1, raw_size, crc = (
                        _u(body, "Q"),
                        _u(body, "Q"),
                        _u(body, "Q"),
                        _u(body, "I"),
                    )
                    compression = _string(body)
                    packed = _take(body, _u(body, "Q"))
                    inner = decompress(packed, compression, raw_size, crc)
                    why = records(BytesIO(inner), len(inner), True)
                    if why:
                        return f"corrupt chunk at byte {start}: {why}"
                elif op in (0x02, 0x0F):  # footer, data end: the data section is over
                    return ""
            except _TruncatedError:
                return f"truncated at byte {start}"
            except (ReaderError, UnicodeDecodeError, struct.error, ValueError) as err:
                return f"corrupt record at byte {start} ({err})"
        return "" if nested else f"ends at byte {end} without the mcap footer (truncated)"

    bio = BytesIO(data)
    bio.seek(len(MCAP_MAGIC))
    problem = records(bio, len(data), False)
    out: dict[str, BagTopic] = {}
    for cid, (topic, sid, qos) in channels.items():
        name, encoding, msgdef = schemas.get(sid, ("", "", ""))
        if topic in out:
            continue
        out[topic] = BagTopic(
            topic, name, msgdef, encoding in ("ros2idl", "omgidl"), tuple(qos), counts.get(cid, 0)
        )
    return out, messages, problem
