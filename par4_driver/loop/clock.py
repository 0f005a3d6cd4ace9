"""Monotonic time → wall-clock (ROS) time, robust to a stall between two clock reads.

The loop runs on ``time.monotonic()``; what it publishes (joint states, output switches, goal
starts) is stamped in ROS time, the system clock. Stamping as ``wall() - (monotonic() - t)``
reads the two clocks one after the other: a host stall or a GIL hand-over between the two reads
(this VM's host stalls it for 1.5-330 ms dozens of times a minute) shifts the stamp by the whole
stall. A vacuum switch stamped 11 ms early made the world judge the grasp 5.5 mm off at
0.5 m/s (a failed grasp of a good pick); a goal stamp mapped that wrong starts the cycle late.

``ClockOffset`` reads the offset between the two clocks tightly (a wall read between two
monotonic reads; of a few tries, the one whose monotonic reads are closest), keeps it, and reads
it again every ``refresh`` seconds; a reading whose bracket is wider than ``max_span`` is used
only when there is nothing better (no good one yet), and read again at the next call. The
offset between the clocks moves by NTP's slew at most (≤ 0.5 ms/s) or by a step of the system
clock, which the refresh follows.
"""

from __future__ import annotations

import time
from collections.abc import Callable

__all__ = ["ClockOffset"]


class ClockOffset:
    """wall − monotonic [ns] (or any clock read by ``read_ns`` against ``time.monotonic_ns``).

    Args:
        read_ns: the other clock, in ns (``time.time_ns`` by default; the driver node passes
            its ROS clock).
        refresh: how often the offset is read again [s].
        max_span: a reading is trusted when its two monotonic reads are at most this far apart
            [s] (its error is at most half of it).
        tries: readings per refresh; the tightest is used.
    """

    def __init__(
        self,
        read_ns: Callable[[], int] = time.time_ns,
        *,
        refresh: float = 1.0,
        max_span: float = 50e-6,
        tries: int = 5,
    ) -> None:
        self._read = read_ns
        self._refresh_ns = round(refresh * 1e9)
        self._max_span_ns = round(max_span * 1e9)
        self._tries = tries
        self._offset_ns: int | None = None
        self._read_at_ns = 0
        self.loose_readings = 0  # refreshes whose every try was bracketed wider than max_span

    def offset_ns(self) -> int:
        """The offset [ns], read again when ``refresh`` has passed since the last good one."""
        now = time.monotonic_ns()
        if self._offset_ns is None or now - self._read_at_ns >= self._refresh_ns:
            self._measure()
        assert self._offset_ns is not None
        return self._offset_ns

    def to_wall_ns(self, t_monotonic: float) -> int:
        """The other clock's time [ns] at the monotonic time ``t_monotonic`` [s]."""
        return round(t_monotonic * 1e9) + self.offset_ns()

    def _measure(self) -> None:
        best_span, best = None, 0
        for _ in range(self._tries):
            m1 = time.monotonic_ns()
            w = self._read()
            m2 = time.monotonic_ns()
            span = m2 - m1
            if best_span is None or span < best_span:
                best_span, best = span, w - (m1 + m2) // 2
            if span <= self._max_span_ns:
                break
        assert best_span is not None
        if best_span <= self._max_span_ns:
            self._offset_ns = best
            self._read_at_ns = time.monotonic_ns()
            return
        self.loose_readings += 1  # keep the offset we trust, and try again at the next call
        if self._offset_ns is None:
            self._offset_ns = best  # nothing better yet
