"""Real-time scheduling for the stack's time-critical processes (Linux ``SCHED_FIFO``)."""

from __future__ import annotations

import os

__all__ = ["set_realtime_priority"]


def set_realtime_priority(priority: int, *, whole_process: bool = False) -> str:
    """Ask for ``SCHED_FIFO`` at ``priority`` (1..99; 0 = leave normal scheduling).

    ``whole_process``: every thread that exists now (e.g. the DDS threads rclpy started, which
    deliver the messages), otherwise the calling thread only. Works as root or with
    CAP_SYS_NICE; otherwise scheduling stays normal. Returns a line saying what happened.
    """
    if priority <= 0:
        return "normal scheduling (realtime_priority = 0)"
    tids = [int(t) for t in os.listdir("/proc/self/task")] if whole_process else [0]
    try:
        for tid in tids:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as err:
        return f"normal scheduling (SCHED_FIFO {priority} refused: {err.strerror})"
    return f"SCHED_FIFO priority {priority}" + (f" ({len(tids)} threads)" if whole_process else "")
