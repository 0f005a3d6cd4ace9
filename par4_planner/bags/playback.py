"""When and how each recorded message is played (ROS-free): rate, start offset, loops.

The messages are played in log-time order (the time the recorder received them): message i is
due ``(t_i − t_0) / rate`` after the start of play, t_0 the first log time at or after the bag's
start + ``start_offset``, up to t_0 + ``duration`` when one is given. A loop plays the same
messages again one ``period`` later in bag time (the played span plus the median interval of its
densest topic), with every stamp shifted by the periods before it, the object ids suffixed
``~<loop>`` and belt positions moved on by the belt travel of the loops before (``Rewrite``), so
stamps keep increasing and ids never collide.

Stamps: by default (a stack on the wall clock) every stamp is shifted so that t_0 maps to the
start of play (``now_ns``); the relative timing of the messages is kept as recorded, so with a
rate other than 1 the stamps run ahead of (behind) the wall clock. With ``clock`` (a stack on
sim time) the stamps stay as recorded and ``clock_ns`` is the time to publish on ``/clock``.
"""

from __future__ import annotations

import itertools
import math
import statistics
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

from rosbags.typesys.store import Typestore

from par4_planner.bags.reader import BagMessage
from par4_planner.bags.rewrite import Rewrite, stamp_ns

__all__ = ["PlayOptions", "Playback", "Scheduled", "belt_span", "stamp_disorder"]

BELT_TYPE = "par4_msgs/msg/ConveyorState"


@dataclass(frozen=True, slots=True)
class PlayOptions:
    """How to play.

    Attributes:
        rate: playback speed factor (2 = twice as fast) > 0.
        start_offset: skip this much of the bag's start [s of log time], >= 0.
        loop: play again and again.
        clock: keep the recorded stamps (for ``/clock``) instead of shifting them to now.
        duration: play at most this much of the bag [s of log time] from the start offset
            (0 = to its end).
    """

    rate: float = 1.0
    start_offset: float = 0.0
    loop: bool = False
    clock: bool = False
    duration: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise ValueError(f"rate = {self.rate}: must be a finite factor > 0")
        if not (math.isfinite(self.start_offset) and self.start_offset >= 0):
            raise ValueError(f"start_offset = {self.start_offset} s: must be >= 0")
        if not (math.isfinite(self.duration) and self.duration >= 0):
            raise ValueError(f"duration = {self.duration} s: must be >= 0 (0 = to the end)")


@dataclass(frozen=True, slots=True)
class Scheduled:
    """One message to play.

    Attributes:
        due: when to publish it [s after the start of play, wall clock].
        loop: which pass over the bag (from 0).
        message: the recorded message.
        rewrite: what to change in it.
        clock_ns: the recorded time it stands for, loops included [ns] (for ``/clock``).
    """

    due: float
    loop: int
    message: BagMessage
    rewrite: Rewrite
    clock_ns: int


def belt_span(
    store: Typestore, messages: Sequence[BagMessage], msgtypes: dict[str, str]
) -> tuple[float, float]:
    """(travel [m], speed [m/s]) of the belt over the messages: last minus first
    ``ConveyorState.position``, and the last velocity; (0, 0) without belt states."""
    belts = [m for m in messages if msgtypes.get(m.topic) == BELT_TYPE]
    if not belts:
        return 0.0, 0.0
    first = store.deserialize_cdr(belts[0].data, BELT_TYPE)
    last = store.deserialize_cdr(belts[-1].data, BELT_TYPE)
    return float(last.position - first.position), float(last.velocity)  # type: ignore[attr-defined]


def stamp_disorder(
    store: Typestore, messages: Sequence[BagMessage], msgtypes: dict[str, str]
) -> dict[str, int]:
    """Per topic, how many messages have a header stamp older than the one before (they are
    played in log-time order all the same)."""
    last: dict[str, int] = {}
    out: dict[str, int] = {}
    for m in messages:
        msg = store.deserialize_cdr(m.data, msgtypes[m.topic])
        header = getattr(msg, "header", None)
        if header is None or not hasattr(header, "stamp"):
            continue
        ns = stamp_ns(header.stamp)
        if ns < last.get(m.topic, -1):
            out[m.topic] = out.get(m.topic, 0) + 1
        last[m.topic] = ns
    return out


def _median_interval(messages: Sequence[BagMessage]) -> int:
    """The median log-time interval [ns] of the topic with the most messages (0 if none)."""
    by_topic: dict[str, list[int]] = {}
    for m in messages:
        by_topic.setdefault(m.topic, []).append(m.log_time)
    if not by_topic:
        return 0
    times = max(by_topic.values(), key=len)
    gaps = [b - a for a, b in itertools.pairwise(times)]
    return int(statistics.median(gaps)) if gaps else 0


class Playback:
    """The schedule of a replay.

    Args:
        messages: what to play, in log-time order.
        options: rate, start offset, loop, clock.
        now_ns: the wall-clock time [ns] at the start of play (stamps are shifted to it).
        belt: (travel [m], speed [m/s]) of the belt over the played span (``belt_span``).
    """

    def __init__(
        self,
        messages: Sequence[BagMessage],
        options: PlayOptions,
        now_ns: int,
        belt: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        self.options = options
        if messages:
            begin = messages[0].log_time + round(options.start_offset * 1e9)
            end = begin + round(options.duration * 1e9) if options.duration else None
            self.messages = [
                m for m in messages if m.log_time >= begin and (end is None or m.log_time < end)
            ]
        else:
            self.messages = []
        self.t0 = self.messages[0].log_time if self.messages else 0
        span = self.messages[-1].log_time - self.t0 if self.messages else 0
        gap = max(_median_interval(self.messages), 1_000_000)
        self.period_ns = span + gap
        travel, speed = belt
        self.loop_travel = travel + speed * gap * 1e-9
        self.shift_ns = 0 if options.clock else now_ns - self.t0

    @property
    def span(self) -> float:
        """Bag time [s] one pass plays (without the loop gap)."""
        return (self.messages[-1].log_time - self.t0) * 1e-9 if self.messages else 0.0

    def __iter__(self) -> Iterator[Scheduled]:
        loop = 0
        while self.messages:
            offset = loop * self.period_ns
            rw = Rewrite(
                stamp_shift_ns=self.shift_ns + offset,
                id_suffix=f"~{loop}" if loop else "",
                belt_offset=loop * self.loop_travel,
            )
            for m in self.messages:
                rel = m.log_time - self.t0 + offset
                yield Scheduled(rel * 1e-9 / self.options.rate, loop, m, rw, m.log_time + offset)
            if not self.options.loop:
                return
            loop += 1
