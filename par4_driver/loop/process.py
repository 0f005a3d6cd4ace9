"""The control loop in its own process: hardware plugin + ``Controller`` at the update rate.

Why a process: in the node's process the loop shares one interpreter lock with rclpy, whose
message conversion, executor and DDS writes (a reliable write can block for ~100 ms holding the
lock) delayed the loop by milliseconds (1 kHz p99 period error 0.4 ms idle, 2–4 ms while
cycling, thousands of overruns a minute). Here the loop owns its interpreter, runs with
``SCHED_FIFO`` when allowed, and never waits for ROS: the node (``nodes/driver.py``) only
translates between ROS and this process.

Protocol (``protocol.py``): typed commands over one ``multiprocessing`` pipe, each answered on
it with ``Ok`` or ``Err``, and events over another (joint states at the joint_states rate, output
switches, goal feedback every ``feedback_period``, goal ends, log lines), never waited for.
ROS-free, SI units, monotonic times from ``time.monotonic()``, which both processes share.

Events are written to a non-blocking pipe from the loop itself (no thread to share the
interpreter with), so a node that is slow to read (a blocked publisher) costs joint-state
samples, never loop periods.
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import gc
import multiprocessing as mp
import os
import pickle
import resource
import select
import signal
import socket
import struct
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from par4_driver.control.controller import Controller, ControllerParams, Goal, GoalStatus, Mode
from par4_driver.control.execution import GoalRejected, JointTrajectoryPlan, ResultCode
from par4_driver.control.outcomes import CommandResult, Outcome
from par4_driver.errors import Par4Error
from par4_driver.hardware.interface import load_plugin
from par4_driver.loop import protocol as pr
from par4_driver.loop.clock import ClockOffset
from par4_driver.loop.realtime import set_realtime_priority
from par4_driver.model.config import load_robot_config

__all__ = ["GoalProxy", "LoopClient", "LoopSpec", "LoopStats"]

#: the loop spins only this last part of each period [s] (see ``_Loop.run``)
SPIN = 5e-5
JS_TAG = pr.JointStateEvent.TAG


@dataclass(frozen=True)
class LoopSpec:
    """Everything the loop process needs (picklable). SI units.

    Attributes:
        robot_config: robot YAML path; plugin: hardware entry-point name; hw_params: its
            parameters; params: ``ControllerParams`` (period = 1 / update rate).
        js_period: joint_states period [s]; feedback_period: goal feedback period [s].
        max_period: watchdog: a single period longer than this stops the robot [s].
        max_overruns_per_s: watchdog: more overruns (> 1.5 periods) within 1 s stop it.
        realtime_priority: SCHED_FIFO priority of the loop (0 = normal scheduling).
    """

    robot_config: str
    plugin: str
    hw_params: dict[str, Any]
    params: ControllerParams
    js_period: float = 0.004
    feedback_period: float = 0.02
    max_period: float = 0.02
    max_overruns_per_s: int = 500
    realtime_priority: int = 50


class LoopStats:
    """Control-loop period statistics over a sliding window (for diagnostics and the bench)."""

    def __init__(self, period: float, window: int = 2000) -> None:
        self.period = period
        self.samples = np.zeros(window)
        self.n = 0
        self.overruns = 0
        self.last: float | None = None
        # where a period's time goes, summed since activation [s]: spinning before the deadline
        # (CPU), working (step, events, commands: CPU unless preempted), late past the deadline
        self.spin = 0.0
        self.work = 0.0
        self.late = 0.0
        # what each overrun came from: the work of the period before ran past this deadline,
        # or the wake-up itself was late (the process was not scheduled: the machine's floor)
        self.longest = 0.0  # longest period since activation [s]
        self.overruns_work = 0
        self.overruns_wake = 0
        self.work_max = 0.0  # longest work of one period [s]
        self.commands = 0.0  # time handling the node's commands [s], and the longest
        self.command_max = 0.0
        self.commands_slow = 0  # periods whose command handling took over COMMAND_SLOW
        self.command_waits = 0  # periods whose command handling blocked (voluntary switch)
        self.gc_time = 0.0  # time in the garbage collector [s], collections, and the longest
        self.gc_runs = 0
        self.gc_max = 0.0
        self._gc_t0 = 0.0

    #: command handling of one period longer than this [s] is counted as slow: a wait on the
    #: node, or a host stall that landed in it (this machine: a few a minute above 5 ms)
    COMMAND_SLOW = 5e-3

    def on_gc(self, phase: str, info: dict[str, Any]) -> None:
        """``gc.callbacks`` hook: time every collection."""
        if phase == "start":
            self._gc_t0 = time.perf_counter()
        else:
            d = time.perf_counter() - self._gc_t0
            self.gc_time += d
            self.gc_runs += 1
            self.gc_max = max(self.gc_max, d)

    def overrun_cause(self, work_end: float, deadline: float) -> None:
        """Classify the overrun that just happened (``tick`` counted it)."""
        if work_end > deadline - SPIN:
            self.overruns_work += 1
        else:
            self.overruns_wake += 1

    def tick(self, now: float) -> float:
        """Record a period ending at ``now`` [s]; return its length [s]."""
        dt = 0.0 if self.last is None else now - self.last
        if self.last is not None:
            self.samples[self.n % self.samples.size] = dt
            self.n += 1
            if dt > 1.5 * self.period:
                self.overruns += 1
            self.longest = max(self.longest, dt)
        self.last = now
        return dt

    def summary(self) -> dict[str, float]:
        """Period p50/p99/max, p99 period error [ms], overruns and cycles since activation."""
        s = self.samples[: min(self.n, self.samples.size)]
        if s.size == 0:
            return {}
        p50, p99 = np.percentile(s, [50, 99])
        return {
            "period_p50_ms": float(p50 * 1e3),
            "period_p99_ms": float(p99 * 1e3),
            "period_max_ms": float(s.max() * 1e3),
            "period_error_p99_ms": float(np.percentile(np.abs(s - self.period), 99) * 1e3),
            "overruns": float(self.overruns),
            "cycles": float(self.n),
            "spin_us_per_period": self.spin / max(self.n, 1) * 1e6,
            "work_us_per_period": self.work / max(self.n, 1) * 1e6,
            "late_us_per_period": self.late / max(self.n, 1) * 1e6,
            "period_longest_ms": self.longest * 1e3,
            "overruns_work": float(self.overruns_work),
            "overruns_wake": float(self.overruns_wake),
            "work_max_ms": self.work_max * 1e3,
            "command_us_per_period": self.commands / max(self.n, 1) * 1e6,
            "command_max_ms": self.command_max * 1e3,
            "commands_slow": float(self.commands_slow),
            "command_waits": float(self.command_waits),
            "gc_runs": float(self.gc_runs),
            "gc_us_per_period": self.gc_time / max(self.n, 1) * 1e6,
            "gc_max_ms": self.gc_max * 1e3,
        }


# ---- the loop process ----------------------------------------------------------------------


class _EventPipe:
    """Writes events to the node without ever blocking the loop (and without a thread).

    The pipe is non-blocking and each event is one ``multiprocessing.Connection`` frame
    (4-byte length + pickle) of at most ``PIPE_BUF`` bytes, which POSIX writes whole or not at
    all. When the node is slow to read and the pipe is full, joint states are dropped (a newer
    one follows within milliseconds); every other event waits in a backlog, in order.
    """

    MAX_FRAME = select.PIPE_BUF

    def __init__(self, conn: Connection) -> None:
        self.conn = conn  # kept open by this object
        self.fd = conn.fileno()
        os.set_blocking(self.fd, False)
        self.backlog: collections.deque[tuple[Any, ...]] = collections.deque()
        self.dropped = 0
        self.broken = False

    def put(self, event: pr.Event) -> None:
        if self.backlog:
            self.flush()
        item = pr.encode(event)
        if self.backlog or not self._write(item):
            if item[0] == JS_TAG:
                self.dropped += 1
            else:
                self.backlog.append(item)

    def flush(self) -> None:
        while self.backlog and self._write(self.backlog[0]):
            self.backlog.popleft()

    def _write(self, item: tuple[Any, ...]) -> bool:
        if self.broken:
            return True  # the node is gone: nothing to tell
        data = pickle.dumps(item, protocol=pickle.HIGHEST_PROTOCOL)
        frame = struct.pack("!i", len(data)) + data
        if len(frame) > self.MAX_FRAME:
            raise ValueError(f"event {item[0]!r} of {len(frame)} bytes exceeds PIPE_BUF")
        try:
            os.write(self.fd, frame)
        except BlockingIOError:
            return False
        except (BrokenPipeError, OSError):
            self.broken = True
        return True

    def close(self) -> None:
        """Deliver the backlog (blocking: the node reads until the pipe closes), then close."""
        if not self.broken:
            os.set_blocking(self.fd, True)
            with contextlib.suppress(BrokenPipeError, OSError):
                while self.backlog:
                    self.conn.send(self.backlog.popleft())
        self.conn.close()


class _CommandReader:
    """Reads the node's commands without ever waiting for the rest of one (and without a thread).

    ``Connection.recv`` waits until a whole command is there; the node writes a command larger
    than 16 KB (a plan part) as a header and then the body, and a node preempted between the
    two (a busy machine: tens of ms) held the loop in ``recv`` that long (watchdog stop). Here
    the bytes that are there are taken (``MSG_DONTWAIT`` on a duplicate of the pipe's socket)
    and a command is handled once it is complete. Frames as ``multiprocessing.Connection``
    writes them: 4-byte big-endian length (or -1 and an 8-byte length), then the pickle.
    """

    def __init__(self, conn: Connection) -> None:
        self.sock = socket.socket(fileno=os.dup(conn.fileno()))
        self.buf = bytearray()
        # asking poll first is cheaper than a recv that fails (0.6 vs 1.5 µs, every period)
        self._poll = select.poll()
        self._poll.register(self.sock, select.POLLIN)

    def wait(self, timeout: float) -> None:
        """Wait up to ``timeout`` [s] for bytes (used while the loop is inactive)."""
        select.select([self.sock], [], [], timeout)

    def ready(self) -> bool:
        """Bytes (or EOF) are waiting: ``take`` has something to read."""
        return bool(self._poll.poll(0))

    def take(self) -> list[pr.Command]:
        """The commands complete by now, in order (raises EOFError when the node is gone)."""
        if not self._poll.poll(0):  # nothing came (a closed pipe polls readable: EOF below)
            return []
        while True:
            try:
                data = self.sock.recv(1 << 16, socket.MSG_DONTWAIT)
            except (BlockingIOError, InterruptedError):
                break
            if not data:
                raise EOFError("the driver node closed the command pipe")
            self.buf += data
            if len(data) < 1 << 16:
                break
        out: list[pr.Command] = []
        buf = self.buf
        while len(buf) >= 4:
            (n,) = struct.unpack_from("!i", buf)
            head = 4
            if n == -1:
                if len(buf) < 12:
                    break
                (n,) = struct.unpack_from("!Q", buf, 4)
                head = 12
            if len(buf) < head + n:
                break
            cmd = pr.decode(pickle.loads(bytes(buf[head : head + n])))
            if not isinstance(cmd, pr.Command):
                raise Par4Error(f"the node sent {cmd!r}, not a command")
            out.append(cmd)
            del buf[: head + n]
        return out


def _short(text: str, limit: int = 1500) -> str:
    """Messages travel in one pipe frame: keep them bounded."""
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _die_with_parent() -> None:
    """SIGTERM this process when the node that started it dies (no orphan loop, ever)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


class _Loop:
    """The loop process's state: controller, timing, goals, events."""

    def __init__(self, spec: LoopSpec, cmd: Connection, events: _EventPipe) -> None:
        self.spec = spec
        self.cmd = cmd  # replies go out on it; commands come in through self.commands
        self.commands = _CommandReader(cmd)
        self.events = events
        config = load_robot_config(Path(spec.robot_config))
        self.hw = load_plugin(spec.plugin)
        self.hw.configure(config, dict(spec.hw_params))
        self.ctl = Controller(config, self.hw, spec.params)
        self.period = spec.params.period
        self.active = False
        self.running = True
        self.stats = LoopStats(self.period)
        self.wall = ClockOffset()  # stamps in ROS time, immune to a stall between clock reads
        self.goals: dict[int, Goal] = {}
        self.next_id = 1
        self.n_events = 0
        self.n_faults = 0
        # (deadline, command): a Deactivate or Shutdown waiting for the controlled stop
        self.deferred: tuple[float, pr.Deactivate | pr.Shutdown] | None = None
        self.staged: dict[str, Any] | None = None  # a large plan arriving in parts
        self.ends: collections.Counter[str] = collections.Counter()  # goal ends by code name

    # ---- commands --------------------------------------------------------------------------

    def handle(self, cmd: pr.Command, now: float) -> pr.Ok | None:
        """Run one command; return its reply (None: the reply comes later, see ``deferred``).

        Raises:
            GoalRejected, Par4Error, ...: the failure ``_reply`` answers with ``Err``.
        """
        ctl = self.ctl
        if cmd.NEEDS_ACTIVE and not self.active:
            why = "the driver is inactive (lifecycle): activate it first"
            if isinstance(cmd, pr.Submit):
                raise GoalRejected(ResultCode.NOT_ACTIVE, why)
            refused = CommandResult(Outcome.INACTIVE, why)
            if isinstance(cmd, pr.Enable | pr.Reset):
                return pr.Ok(pr.ModeResult(refused, ctl.mode))
            return pr.Ok(refused)
        match cmd:
            case pr.Stage(offset, total, part):  # a part of a large plan (LoopClient.submit)
                return pr.Ok(self._stage(offset, total, part))
            case pr.Submit(plan, t_submit):
                goal = ctl.submit(self._unstage() if plan is None else plan, max(t_submit, now))
                gid = self.next_id
                self.next_id += 1
                self.goals[gid] = goal
                return pr.Ok(pr.Submitted(gid, goal.plan.start))
            case pr.Cancel(gid):
                target = self.goals.get(gid)
                if target is not None:
                    ctl.cancel(target, now)
                return pr.Ok()
            case pr.Stop(reason):
                ctl.stop(now, reason)
                return pr.Ok(ctl.mode)
            case pr.Enable():
                result = ctl.reset(now)
                if result.ok:
                    result = ctl.enable(now)
                return pr.Ok(pr.ModeResult(result, ctl.mode))
            case pr.Reset():
                return pr.Ok(pr.ModeResult(ctl.reset(now), ctl.mode))
            case pr.Home(joints):
                return pr.Ok(ctl.home(now, np.asarray(joints, dtype=float)))
            case pr.SetParams(params):
                ctl.set_params(params)
                return pr.Ok()
            case pr.Inject(params):
                self.hw.inject(**params)
                return pr.Ok()
            case pr.Status():
                return pr.Ok(self.status())
            case pr.Activate():
                return pr.Ok(self.activate(now))
            case pr.Deactivate() | pr.Shutdown():
                if not self.active:
                    self.running = not isinstance(cmd, pr.Shutdown)
                    return pr.Ok()
                ctl.stop(now, "driver deactivated")
                self.deferred = (now + 1.0, cmd)
                return None
        raise Par4Error(f"unknown loop command {cmd!r}")

    def _stage(self, offset: int, total: int, part: dict[str, Any]) -> int:
        """Copy one part of a large plan into preallocated arrays (a bounded copy per period)."""
        if offset == 0:
            self.staged = {"total": total, "meta": part.pop("meta"), "arrays": {}}
        st = self.staged
        if st is None or st["total"] != total:
            raise Par4Error("plan part out of sequence (no plan being staged)")
        for key, chunk in part.items():
            arr = st["arrays"].get(key)
            if arr is None:
                shape = (total - (1 if key in ("C", "E") else 0), *chunk.shape[1:])
                arr = st["arrays"][key] = np.empty(shape)
            arr[offset : offset + chunk.shape[0]] = chunk
        return offset + int(next(iter(part.values())).shape[0])

    def _unstage(self) -> JointTrajectoryPlan:
        st, self.staged = self.staged, None
        if st is None:
            raise Par4Error("submit of a staged plan, but no plan was staged")
        a = st["arrays"]
        plan: JointTrajectoryPlan = st["meta"]
        plan.t, plan.q = a["t"], a["q"]
        plan.qd, plan.qdd, plan.effort = a.get("qd"), a.get("qdd"), a.get("effort")
        plan._coef = (plan.t, a["C"], a["E"])
        return plan

    def status(self) -> dict[str, Any]:
        """The ``Status`` reply: mode, reason, goal ends, faults, hardware, loop statistics."""
        ctl = self.ctl
        return {
            "mode": ctl.mode.value,
            "reason": ctl.reason,
            "goal_ends": dict(self.ends),
            "faults": len(ctl.faults),
            "max_following_error": float(ctl.max_following_error),
            "hardware": {k: str(v) for k, v in self.hw.status().items()},
            "loop": self.stats.summary() if self.active else {},
        }

    def activate(self, now: float) -> CommandResult:
        """Activate the hardware and enable the controller on the state read now."""
        self.hw.activate()
        self.ctl.disable()  # whatever was enabled before: hold the state read now
        self.ctl.step(now)  # read the joint state the controller will hold
        msg = self.ctl.enable(now)
        self.stats = LoopStats(self.period)
        self.active = True
        self.log(
            "info", f"control loop: {set_realtime_priority(int(self.spec.realtime_priority))}"
        )
        return msg

    def _finish_deferred(self, now: float) -> None:
        assert self.deferred is not None
        deadline, cmd = self.deferred
        if self.ctl.mode is Mode.STOPPING and now < deadline:
            return
        self.ctl.disable()
        self.hw.deactivate()
        self.active = False
        self.deferred = None
        self._goal_events()
        if isinstance(cmd, pr.Shutdown):
            self.running = False
        self.cmd.send(pr.encode(pr.Ok()))

    def _reply(self, cmd: pr.Command, now: float) -> None:
        reply: pr.Ok | pr.Err | None
        try:
            reply = self.handle(cmd, now)
        except GoalRejected as err:
            reply = pr.Err("GoalRejected", int(err.code), str(err))
        except Exception as err:  # every failure is an answer, never a dead loop
            reply = pr.Err(type(err).__name__, None, str(err))
        if reply is not None:
            self.cmd.send(pr.encode(reply))

    # ---- loop ------------------------------------------------------------------------------

    def log(self, level: str, text: str) -> None:
        self.events.put(pr.LogEvent(level, _short(text)))

    def run(self) -> None:
        period = self.period
        js_every = max(1, round(self.spec.js_period / period))
        fb_every = max(1, round(self.spec.feedback_period / period))
        recent: collections.deque[float] = collections.deque()
        k = 0
        next_t = t_work = time.monotonic()
        while self.running:
            if not self.active:
                self.commands.wait(0.02)
                for req in self.commands.take():
                    self._reply(req, time.monotonic())
                    next_t = time.monotonic()
                    k = 0
                continue
            next_t += period
            # Sleep to just before the deadline, then spin the last SPIN seconds: time.sleep
            # (clock_nanosleep to an absolute time, no timer slack at SCHED_FIFO) wakes ~50 µs
            # late here; spinning the last 0.2 ms cost 20 % of a core for nothing the motion
            # needs (the set-point is sampled at the real time of each period).
            t_sleep = time.monotonic()
            remaining = next_t - t_sleep
            if remaining > SPIN:
                time.sleep(remaining - SPIN)
            t_spin = time.monotonic()
            while time.monotonic() < next_t:
                pass
            now = time.monotonic()
            stats = self.stats
            stats.spin += max(min(now, next_t) - t_spin, 0.0)
            stats.late += max(now - next_t, 0.0)
            if k:
                stats.work += t_sleep - t_work
                stats.work_max = max(stats.work_max, t_sleep - t_work)
            dt = stats.tick(now)
            if k and dt > 1.5 * period:
                stats.overrun_cause(t_sleep, next_t)
            if now - next_t > period:  # fell behind by a whole period: resynchronise
                next_t = now
            if dt > 1.5 * period:
                recent.append(now)
            while recent and now - recent[0] > 1.0:
                recent.popleft()
            if dt > self.spec.max_period or len(recent) > self.spec.max_overruns_per_s:
                self.ctl.stop(
                    now,
                    f"watchdog: control loop missed its deadline (period {dt * 1e3:.1f} ms, "
                    f"{len(recent)} overruns in 1 s)",
                )
            t_work = now
            self.ctl.step(now)
            k += 1
            if k % js_every == 0 and self.ctl.measured is not None:
                stamp = self.wall.to_wall_ns(now)
                q, qd, eff = self.ctl.measured
                self.events.put(pr.JointStateEvent(stamp, q.tolist(), qd.tolist(), eff.tolist()))
            self._output_events()
            if k % fb_every == 0:
                self._feedback()
            self._goal_events()
            self.events.flush()
            if self.deferred is not None:
                self._finish_deferred(now)
            if self.commands.ready():  # most periods: nothing came, nothing to measure
                t_cmd = time.monotonic()
                waits = resource.getrusage(resource.RUSAGE_THREAD).ru_nvcsw
                for req in self.commands.take():
                    self._reply(req, now)
                d_cmd = time.monotonic() - t_cmd
                # a voluntary context switch meanwhile: the loop waited (in recv, on a full
                # reply pipe, a lock); a host stall is no switch of ours and is not counted
                waits = resource.getrusage(resource.RUSAGE_THREAD).ru_nvcsw - waits
                stats.commands += d_cmd
                stats.command_max = max(stats.command_max, d_cmd)
                stats.commands_slow += d_cmd > stats.COMMAND_SLOW
                stats.command_waits += waits > 0

    def _output_events(self) -> None:
        ev = self.ctl.output_events
        if len(ev) > self.n_events:
            goal = self.ctl.goal
            for t_mono, name, value in ev[self.n_events :]:
                start = goal.plan.start if goal is not None else t_mono
                stamp = self.wall.to_wall_ns(t_mono)
                self.events.put(pr.OutputEvent(stamp, name, bool(value), max(t_mono - start, 0.0)))
            self.n_events = len(ev)

    def _feedback(self) -> None:
        goal = self.ctl.goal
        if goal is None or goal.desired is None or goal.actual is None or goal.done.is_set():
            return
        for gid, g in self.goals.items():
            if g is goal:
                desired = tuple(a.tolist() for a in goal.desired)
                actual = tuple(a.tolist() for a in goal.actual)
                self.events.put(pr.FeedbackEvent(gid, desired, actual, float(goal.progress)))
                return

    def _goal_events(self) -> None:
        faults = self.ctl.faults
        while self.n_faults < len(faults):
            self.log("error", f"control loop {faults[self.n_faults]}")
            self.n_faults += 1
        for gid in [g for g, goal in self.goals.items() if goal.done.is_set()]:
            goal = self.goals.pop(gid)
            self.ends[goal.code.name] += 1
            if goal.code is not ResultCode.SUCCESSFUL:
                if goal.replanned:
                    level = "info"  # a re-target of its slot: routine
                elif goal.code in (ResultCode.PREEMPTED, ResultCode.CANCELED):
                    level = "warning"
                else:
                    level = "error"
                self.log(level, f"goal {gid} ended {goal.code.name}: {goal.message}")
            self.events.put(
                pr.GoalDoneEvent(
                    gid,
                    goal.status.value,
                    int(goal.code),
                    _short(goal.message),
                    np.asarray(goal.max_error, dtype=float).tolist(),
                    np.asarray(goal.final_error, dtype=float).tolist(),
                    goal.started_at,
                )
            )


def _child_main(spec: LoopSpec, cmd: Connection, evt: Connection) -> None:
    """Entry point of the loop process."""
    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C: the node stops the robot, then us
    sys.setswitchinterval(2e-4)  # hand the interpreter back to the loop quickly
    events = _EventPipe(evt)
    try:
        loop = _Loop(spec, cmd, events)
    except Exception as err:
        cmd.send(pr.encode(pr.Err(type(err).__name__, None, str(err))))
        events.close()
        return
    # Full garbage collections stop the loop for milliseconds: collect rarely, and move the
    # start-up objects out of the collector's sight.
    gc.collect()
    gc.set_threshold(50_000, 50, 100)
    gc.freeze()
    gc.callbacks.append(lambda phase, info: loop.stats.on_gc(phase, info))
    cmd.send(pr.encode(pr.Ok({"hardware": {k: str(v) for k, v in loop.hw.status().items()}})))
    try:
        loop.run()
    finally:
        events.close()


# ---- the node's side ------------------------------------------------------------------------


@dataclass
class GoalProxy:
    """The node's view of a goal running in the loop process (updated by its events)."""

    gid: int
    start: float  # monotonic start time [s]
    status: GoalStatus | None = None  # once done
    code: ResultCode = ResultCode.SUCCESSFUL
    message: str = ""
    max_error: list[float] = field(default_factory=lambda: [0.0] * 4)
    final_error: list[float] = field(default_factory=lambda: [0.0] * 4)
    started_at: float | None = None  # monotonic time the trajectory started [s] (see Goal)
    desired: tuple[list[float], list[float], list[float]] | None = None  # (q, q̇, q̈)
    actual: tuple[list[float], list[float], list[float]] | None = None  # (q, q̇, effort)
    progress: float = 0.0
    done: threading.Event = field(default_factory=threading.Event)


class LoopClient:
    """Starts the loop process and talks to it (commands, events, goals); node side.

    ``on_event(event)`` is called from a reader thread for ``JointStateEvent``, ``OutputEvent``
    and ``LogEvent``, and with an ``ExitEvent`` if the process ends without being asked to
    (feedback and goal ends update the ``GoalProxy`` of their goal).
    """

    def __init__(
        self,
        spec: LoopSpec,
        on_event: Callable[[pr.Event], None],
        start_timeout: float = 60.0,
    ) -> None:
        ctx = mp.get_context("spawn")  # never fork a process that runs DDS threads
        self._cmd, child_cmd = ctx.Pipe()
        evt_read, evt_write = ctx.Pipe(duplex=False)
        self._evt = evt_read
        self._lock = threading.Lock()
        self._goal_lock = threading.Lock()
        self._goals: dict[int, GoalProxy] = {}
        self._on_event = on_event
        self._closing = False
        self.process = ctx.Process(
            target=_child_main, args=(spec, child_cmd, evt_write), name="par4_loop", daemon=True
        )
        self.process.start()
        child_cmd.close()
        evt_write.close()
        self.info = self._answer(start_timeout, "start")
        self._reader = threading.Thread(target=self._read, name="par4_loop_reader", daemon=True)
        self._reader.start()

    # ---- commands --------------------------------------------------------------------------

    def call(self, cmd: pr.Command, timeout: float = 10.0) -> Any:
        """Send a command and return the value of its ``Ok`` (``protocol`` says which for each
        command); raise ``GoalRejected`` / ``Par4Error`` for its ``Err``."""
        with self._lock:
            if not self.process.is_alive():
                raise Par4Error(f"control loop process is not running (exit {self.exitcode})")
            self._cmd.send(pr.encode(cmd))
            return self._answer(timeout, cmd.TAG)

    def _answer(self, timeout: float, what: str) -> Any:
        deadline = time.monotonic() + timeout
        while not self._cmd.poll(0.05):
            if not self.process.is_alive() and not self._cmd.poll():
                raise Par4Error(
                    f"control loop process exited (code {self.process.exitcode}) during {what}"
                )
            if time.monotonic() > deadline:
                raise Par4Error(f"control loop process did not answer {what!r} in {timeout} s")
        try:
            reply = pr.decode(self._cmd.recv())
        except EOFError as err:
            raise Par4Error(f"control loop process closed its pipe during {what}") from err
        if isinstance(reply, pr.Ok):
            return reply.value
        assert isinstance(reply, pr.Err), reply
        if reply.kind == "GoalRejected" and reply.code is not None:
            raise GoalRejected(ResultCode(reply.code), reply.message)
        raise Par4Error(reply.message)

    #: plans longer than this travel in parts of this many points (~40 KB pickled, within the
    #: 64 KB pipe buffer): the loop reads a command whole once it is there, while a larger one
    #: made it wait in recv for the node to be scheduled again (27 ms periods on a loaded
    #: machine with 1000-point parts)
    STAGE_POINTS = 100

    def submit(self, plan: JointTrajectoryPlan, now: float) -> GoalProxy:
        """Submit a goal (raises ``GoalRejected`` with the controller's code).

        The plan's interpolation coefficients are computed here, in the node's process; a long
        plan is sent in parts (``stage``) that the loop copies between periods, then submitted.
        """
        plan._coefficients()
        # Held across the call: the reader applies this goal's events only once it is known.
        with self._goal_lock:
            if plan.t.size > self.STAGE_POINTS:
                self._stage(plan)
                sub = self.call(pr.Submit(None, now))
            else:
                sub = self.call(pr.Submit(plan, now))
            proxy = GoalProxy(sub.goal_id, sub.start)
            self._goals[sub.goal_id] = proxy
            return proxy

    def _stage(self, plan: JointTrajectoryPlan) -> None:
        _, C, E = plan._coefficients()
        given = {"t": plan.t, "q": plan.q, "qd": plan.qd, "qdd": plan.qdd, "effort": plan.effort}
        arrays = {k: v for k, v in given.items() if v is not None} | {"C": C, "E": E}
        empty = np.zeros((0, 4))
        meta = replace(plan, t=np.zeros(0), q=empty, qd=None, qdd=None, effort=None)
        total, step = int(plan.t.size), self.STAGE_POINTS
        for offset in range(0, total, step):
            rows = {k: v[offset : offset + step] for k, v in arrays.items()}
            part: dict[str, Any] = {k: v for k, v in rows.items() if v.shape[0] > 0}
            if offset == 0:
                part["meta"] = meta
            self.call(pr.Stage(offset, total, part))

    def cancel(self, goal: GoalProxy) -> None:
        """Cancel a goal (see ``protocol.Cancel``)."""
        self.call(pr.Cancel(goal.gid))

    @property
    def exitcode(self) -> int | None:
        return self.process.exitcode

    def close(self, timeout: float = 5.0) -> None:
        """Stop the robot (controlled stop), end the loop process and wait for it."""
        self._closing = True
        if self.process.is_alive():
            with contextlib.suppress(Par4Error, BrokenPipeError, OSError):
                self.call(pr.Shutdown(), timeout=timeout)
            self.process.join(timeout)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(2.0)
        self._reader.join(2.0)
        self._abort_open_goals("driver shut down")

    # ---- events ----------------------------------------------------------------------------

    def _read(self) -> None:
        while True:
            try:
                item = self._evt.recv()
            except (EOFError, OSError):
                break
            batch = [item]
            while len(batch) < 500 and self._evt.poll():
                try:
                    batch.append(self._evt.recv())
                except (EOFError, OSError):
                    break
            # every joint state of a backlog is published, in order: joint_states is a record
            # (the world judges grasps and releases from it, bags keep it, identification
            # needs every sample); publishing only the newest of a backlog left 176-328 ms
            # holes whenever goal validation held this process (the world then could not see
            # 4 releases of 150, the same ones in every replay of the bundled bag)
            for wire in batch:
                event = pr.decode(wire)
                if isinstance(event, pr.FeedbackEvent | pr.GoalDoneEvent):
                    self._goal_event(event)
                    continue
                try:
                    self._on_event(event)  # type: ignore[arg-type]
                except Exception as err:  # the reader must outlive any handler's failure
                    print(f"par4_loop_reader: event {event.TAG!r} handler failed: {err!r}")
        self._abort_open_goals(f"control loop process exited (code {self.process.exitcode})")
        if not self._closing:
            self.process.join(1.0)
            self._on_event(pr.ExitEvent(self.process.exitcode))

    def _goal_event(self, event: pr.FeedbackEvent | pr.GoalDoneEvent) -> None:
        with self._goal_lock:
            proxy = self._goals.get(event.goal_id)
            if proxy is None:  # a goal whose submit call gave up waiting: nobody to tell
                return
            self._apply(proxy, event)
            if isinstance(event, pr.GoalDoneEvent):
                del self._goals[event.goal_id]

    @staticmethod
    def _apply(proxy: GoalProxy, event: pr.FeedbackEvent | pr.GoalDoneEvent) -> None:
        if isinstance(event, pr.FeedbackEvent):
            proxy.desired, proxy.actual, proxy.progress = (
                event.desired,
                event.actual,
                event.progress,
            )
            return
        proxy.status, proxy.code = GoalStatus(event.status), ResultCode(event.code)
        proxy.message = event.message
        proxy.max_error, proxy.final_error = event.max_error, event.final_error
        proxy.started_at = event.started_at
        proxy.done.set()

    def _abort_open_goals(self, why: str) -> None:
        with self._goal_lock:
            for proxy in self._goals.values():
                if not proxy.done.is_set():
                    proxy.status, proxy.code = GoalStatus.ABORTED, ResultCode.HARDWARE_ERROR
                    proxy.message = why
                    proxy.done.set()
            self._goals.clear()
