"""ClockOffset: monotonic → wall stamps that a stall between two clock reads cannot shift."""

from __future__ import annotations

import time

from par4_driver.loop.clock import ClockOffset


class StallingClock:
    """time.time_ns, but the calls listed in ``stall_on`` take ``stall`` seconds first (a host
    stall or a GIL hand-over between the monotonic reads around it), and ``step`` [ns] is
    added to every reading after ``step_after`` calls (the system clock stepped)."""

    def __init__(self, stall_on=(), stall: float = 0.02, step: int = 0, step_after: int = 10**9):
        self.calls = 0
        self.stall_on, self.stall = set(stall_on), stall
        self.step, self.step_after = step, step_after

    def __call__(self) -> int:
        self.calls += 1
        if self.calls in self.stall_on:
            time.sleep(self.stall)
        return time.time_ns() + (self.step if self.calls > self.step_after else 0)


def true_offset() -> int:
    return min(
        ((m2 := time.monotonic_ns()) - m1, w - (m1 + m2) // 2)
        for m1, w in ((time.monotonic_ns(), time.time_ns()) for _ in range(20))
    )[1]


def test_a_stall_inside_every_try_of_a_refresh_keeps_the_good_offset() -> None:
    clock = StallingClock(stall_on=range(2, 20))  # the first reading is clean, then all stall
    off = ClockOffset(clock, refresh=0.0, tries=5)
    first = off.offset_ns()
    assert abs(first - true_offset()) < 1e6  # 1 ms (a clean reading: microseconds)
    for _ in range(2):  # refreshes whose every try stalls 20 ms between the monotonic reads
        assert off.offset_ns() == first
    assert off.loose_readings == 2


def test_one_stalled_try_is_outvoted_by_a_clean_one() -> None:
    clock = StallingClock(stall_on={1})  # the very first try stalls, the next is clean
    off = ClockOffset(clock)
    assert abs(off.offset_ns() - true_offset()) < 1e6
    assert off.loose_readings == 0


def test_a_step_of_the_system_clock_is_followed_at_the_refresh() -> None:
    clock = StallingClock(step=5_000_000_000, step_after=1)  # +5 s after the first reading
    off = ClockOffset(clock, refresh=0.05)
    before = off.offset_ns()
    assert off.offset_ns() == before  # kept within the refresh period
    time.sleep(0.06)
    assert abs(off.offset_ns() - before - 5_000_000_000) < 1e6
    t = time.monotonic()
    assert abs(off.to_wall_ns(t) - (round(t * 1e9) + off.offset_ns())) == 0
