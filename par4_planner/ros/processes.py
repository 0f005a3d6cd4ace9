"""Start the installed par4 executables as child processes, wait for them, stop them: no orphans.

What ``ros2 run par4_driver <name>`` does, as a library for the tools (demo, bringup) and the
benches: find ``lib/par4_driver/<name>`` on ``AMENT_PREFIX_PATH``, start it with ``--ros-args
--params-file ...``, read its combined stdout/stderr line by line in a thread, and wait for its
readiness line. Each child runs in a process group of its own (a Ctrl-C in the terminal reaches
only the parent, which decides how to stop the children) and gets ``PR_SET_PDEATHSIG`` (the
kernel sends it SIGTERM when the parent dies, even by SIGKILL). Stopping signals the whole group
(the driver's control-loop process is in it): SIGINT, then SIGTERM, then SIGKILL, each after a
timeout; whatever of the group outlives its leader is terminated too.

No rclpy here: this module only starts and stops programs.
"""

from __future__ import annotations

import contextlib
import ctypes
import enum
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "NodeProcess",
    "Readiness",
    "StopTimeouts",
    "describe_exit",
    "installed_executable",
    "installed_executables",
    "is_installed",
    "live_group_members",
    "ros_command",
    "start_node",
    "stop_node",
]

PACKAGE = "par4_driver"  # the ament package whose lib/ holds every par4 executable


def _lib_dirs() -> list[Path]:
    """``<prefix>/lib/par4_driver`` for every prefix on AMENT_PREFIX_PATH, in order."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    return [Path(p) / "lib" / PACKAGE for p in prefixes]


def installed_executables() -> list[str]:
    """Names of the executables installed in ``lib/par4_driver`` (sorted, no duplicates)."""
    names = {
        p.name
        for d in _lib_dirs()
        if d.is_dir()
        for p in d.iterdir()
        if p.is_file() and os.access(p, os.X_OK)
    }
    return sorted(names)


def is_installed(name: str) -> bool:
    """Whether ``ros2 run par4_driver <name>`` would find an executable."""
    return any((d / name).is_file() for d in _lib_dirs())


def installed_executable(name: str) -> Path:
    """Return ``<prefix>/lib/par4_driver/<name>``, the first found on AMENT_PREFIX_PATH.

    Raises:
        FileNotFoundError: no prefix has it; the message lists what is installed.
    """
    for d in _lib_dirs():
        path = d / name
        if path.is_file():
            return path
    if not _lib_dirs():
        raise FileNotFoundError(
            f"executable '{name}' not found: AMENT_PREFIX_PATH is empty (run through tools/run, "
            "or source install/setup.bash)"
        )
    raise FileNotFoundError(
        f"executable '{name}' is not installed in lib/{PACKAGE} on AMENT_PREFIX_PATH "
        f"(installed: {', '.join(installed_executables()) or 'none'})"
    )


def ros_command(name: str, params_file: str | Path, ros_args: Sequence[str] = ()) -> list[str]:
    """The command line of an installed executable: ``<path> --ros-args --params-file F ...``."""
    return [
        str(installed_executable(name)),
        "--ros-args",
        "--params-file",
        str(params_file),
        *ros_args,
    ]


def describe_exit(code: int | None) -> str:
    """``exit 0``, ``exit 1``, or ``killed by SIGKILL`` for a ``Popen.returncode``."""
    if code is None:
        return "still running"
    if code < 0:
        with contextlib.suppress(ValueError):
            return f"exit {code} (killed by {signal.Signals(-code).name})"
    return f"exit {code}"


def live_group_members(pgid: int) -> list[int]:
    """Pids of the processes of group ``pgid`` that are alive (zombies excluded), from /proc."""
    members = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path("/proc", entry, "stat").read_text()
        except OSError:  # ended while we looked
            continue
        # pid (comm) state ppid pgrp ...: comm may hold spaces and parentheses
        fields = stat[stat.rindex(")") + 2 :].split()
        if int(fields[2]) == pgid and fields[0] not in ("Z", "X"):
            members.append(int(entry))
    return members


def _die_with_parent(parent: int) -> Callable[[], None]:
    """The child's pre-exec hook: SIGTERM when the parent dies, and stop if it already has."""

    def hook() -> None:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        if os.getppid() != parent:  # the parent died between fork and prctl
            os._exit(1)

    return hook


class Readiness(enum.Enum):
    """How waiting for a readiness line ended."""

    READY = "ready"
    EXITED = "exited"
    TIMED_OUT = "timed out"
    ABORTED = "aborted"


@dataclass(frozen=True, slots=True)
class StopTimeouts:
    """How long a stop waits after each signal before the next one [s]."""

    sigint: float = 10.0
    sigterm: float = 5.0
    sigkill: float = 3.0

    def __post_init__(self) -> None:
        for field in ("sigint", "sigterm", "sigkill"):
            if not getattr(self, field) > 0:
                raise ValueError(f"StopTimeouts.{field} must be > 0 s, got {getattr(self, field)}")


class NodeProcess:
    """One program running as a child process, its output read line by line in a thread.

    ``lines`` holds the output lines (each ending in a newline): all of them, or the last
    ``keep`` when ``keep`` is given (a long-running stack must not grow without bound).
    ``on_line`` is called from the reader thread with each line (without its newline) before the
    readiness check, so a line is always handled before anyone learns the node is ready.

    The process must be started from a thread that lives as long as the child should:
    ``PR_SET_PDEATHSIG`` fires when the thread that forked it ends.
    """

    def __init__(
        self,
        name: str,
        argv: Sequence[str],
        *,
        ready: str | None = None,
        on_line: Callable[[str], None] | None = None,
        keep: int | None = None,
        env: dict[str, str] | None = None,
    ) -> None:
        self.name = name
        self.argv = list(argv)
        self.lines: list[str] | deque[str] = [] if keep is None else deque(maxlen=keep)
        self.ready = threading.Event()
        self.stop_signal: signal.Signals | None = None  # the last signal stop() had to send
        self._ready_re = re.compile(ready) if ready is not None else None
        self._on_line = on_line
        self._lock = threading.Lock()
        child_env = dict(os.environ if env is None else env)
        # print() of a Python node through a pipe is block-buffered: a readiness line printed
        # that way would arrive only when the buffer fills
        child_env.setdefault("PYTHONUNBUFFERED", "1")
        self.started = time.monotonic()
        self.proc = subprocess.Popen(
            self.argv,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            errors="replace",
            start_new_session=True,
            preexec_fn=_die_with_parent(os.getpid()),
            env=child_env,
        )
        self.pid = self.proc.pid
        self._reader = threading.Thread(target=self._read, name=f"{name}_output", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            if not line.endswith("\n"):
                line += "\n"
            with self._lock:
                self.lines.append(line)
            if self._on_line is not None:
                try:
                    self._on_line(line[:-1])
                except Exception as err:  # keep reading: a child whose pipe fills up blocks
                    self._on_line = None
                    sys.stderr.write(f"{self.name}: output handler failed ({err!r}); ignored\n")
            if self._ready_re is not None and self._ready_re.search(line):
                self.ready.set()

    def tail(self, n: int = 20) -> list[str]:
        """The last ``n`` output lines, without newlines."""
        with self._lock:
            return [line[:-1] for line in list(self.lines)[-n:]]

    @property
    def returncode(self) -> int | None:
        """The exit status once the process has ended (reaped), else None (negative: signal)."""
        return self.proc.poll()

    def wait_ready(
        self, timeout: float, abort: Callable[[], bool] | None = None, poll: float = 0.05
    ) -> Readiness:
        """Wait for the readiness line, the process's end, ``timeout`` [s], or ``abort()``."""
        if self._ready_re is None:
            raise ValueError(f"{self.name}: no readiness pattern was given")
        deadline = time.monotonic() + timeout
        while True:
            if self.ready.wait(min(poll, max(deadline - time.monotonic(), 0.0))):
                return Readiness.READY
            if self.returncode is not None:
                self._reader.join(1.0)  # a ready line may be the last thing it printed
                return Readiness.READY if self.ready.is_set() else Readiness.EXITED
            if abort is not None and abort():
                return Readiness.ABORTED
            if time.monotonic() >= deadline:
                return Readiness.TIMED_OUT

    def stop(
        self,
        timeouts: StopTimeouts = StopTimeouts(),
        hurry: Callable[[], bool] | None = None,
        *,
        skip_sigint: bool = False,
    ) -> int:
        """Stop the process group (SIGINT, SIGTERM, SIGKILL); reap; return the exit status.

        ``hurry()`` returning True cuts the current wait short and sends the next signal (a
        second Ctrl-C). ``skip_sigint`` starts with SIGTERM: for a Python program that may not
        have installed its handlers yet, SIGINT raises KeyboardInterrupt wherever it is (even
        in the interpreter's start-up, which then ends with status 1 and a traceback) while
        SIGTERM's default action ends it at once. Members of the group that outlive the
        leader are terminated as well.
        """
        for sig, wait in (
            (signal.SIGINT, timeouts.sigint),
            (signal.SIGTERM, timeouts.sigterm),
            (signal.SIGKILL, timeouts.sigkill),
        ):
            if self.returncode is not None:
                break
            if skip_sigint and sig is signal.SIGINT:
                continue
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.pid, sig)
            self.stop_signal = sig
            deadline = time.monotonic() + wait
            while self.returncode is None and time.monotonic() < deadline:
                if hurry is not None and hurry():
                    break
                with contextlib.suppress(subprocess.TimeoutExpired):
                    self.proc.wait(0.05)
        self.proc.wait()  # after SIGKILL: only an uninterruptible sleep could delay this
        self.end_group()
        return self.proc.returncode

    def end_group(self, grace: float = 2.0) -> None:
        """Terminate what is left of the process group once its leader has ended; close output.

        The leader's own children (the driver's control loop) get SIGTERM and ``grace`` seconds,
        then SIGKILL. The leader must have been reaped (``returncode`` not None).
        """
        if self.returncode is None:
            raise RuntimeError(f"{self.name} (pid {self.pid}) is still running")
        for sig in (signal.SIGTERM, signal.SIGKILL):
            if not live_group_members(self.pid):
                break
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.pid, sig)
            deadline = time.monotonic() + grace
            while live_group_members(self.pid) and time.monotonic() < deadline:
                time.sleep(0.02)
        self._reader.join(2.0)
        if self.proc.stdout is not None and not self._reader.is_alive():
            self.proc.stdout.close()


def start_node(
    name: str,
    params_file: str | Path,
    ready: str,
    timeout: float = 30.0,
    extra: Sequence[str] = (),
) -> NodeProcess:
    """Start an installed executable with ``--ros-args --params-file``; wait for ``ready``.

    ``extra`` are more ROS arguments (``-p key:=value``). All output is kept in ``.lines``.

    Raises:
        RuntimeError: it ended or did not print ``ready`` within ``timeout`` [s] (it is stopped
            first); the message holds its last output lines.
    """
    proc = NodeProcess(name, ros_command(name, params_file, extra), ready=ready)
    outcome = proc.wait_ready(timeout)
    if outcome is not Readiness.READY:
        code = proc.stop()
        how = f"within {timeout} s" if outcome is Readiness.TIMED_OUT else "before it ended"
        raise RuntimeError(
            f"{name} did not print /{ready}/ {how} ({describe_exit(code)}):\n"
            + "\n".join(proc.tail(30))
        )
    return proc


def stop_node(proc: NodeProcess, timeouts: StopTimeouts = StopTimeouts(5.0, 3.0, 2.0)) -> int:
    """Stop a node started by ``start_node``; return its exit status."""
    return proc.stop(timeouts)
