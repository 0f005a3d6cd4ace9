"""Test infrastructure for real ROS processes: isolated DDS domain, subprocess nodes, spinning.

Used by ``conftest.py`` (fixtures) and directly by integration tests. Nothing here imitates ROS:
processes are the installed executables (or test peers) started with ``--ros-args`` and talk over
Fast DDS on this run's own ``ROS_DOMAIN_ID`` with localhost-only discovery.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
INSTALL = REPO / "install"
LIB_DIR = INSTALL / "par4_driver" / "lib" / "par4_driver"


def isolate_dds() -> int:
    """Give this test run its own DDS domain and keep discovery on localhost; return the domain id.

    ``PAR4_TEST_DOMAIN_ID`` forces a domain; otherwise it is derived from the pid so that parallel
    runs on one machine (several checkouts, CI jobs) do not see each other. Must run before
    ``rclpy.init``; child processes inherit the environment.
    """
    if "PAR4_TEST_DOMAIN_ID" in os.environ:
        domain = int(os.environ["PAR4_TEST_DOMAIN_ID"])
    else:
        domain = 1 + os.getpid() % 100  # 1..100: valid DDS port range on Linux, avoids default 0
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Jazzy; the range above replaces it
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    os.environ["PYTHONUNBUFFERED"] = "1"
    return domain


def installed_executable(name: str) -> Path:
    """Return the path of an executable installed by par4_driver (what ``ros2 run`` starts)."""
    path = LIB_DIR / name
    if not path.exists():
        installed = sorted(p.name for p in LIB_DIR.glob("*")) if LIB_DIR.exists() else []
        raise FileNotFoundError(
            f"executable '{name}' is not installed in {LIB_DIR} (installed: {installed}); "
            "run 'make setup'"
        )
    return path


def _die_with_parent() -> None:
    """Ask the kernel to SIGTERM the child when the test process dies (no orphans, ever)."""
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    pr_set_pdeathsig = 1
    libc.prctl(pr_set_pdeathsig, signal.SIGTERM)


class RosProcess:
    """A ROS program running as a subprocess, with its combined output captured line by line.

    ``nice`` > 0 runs it at that lower CPU priority (``nice(2)``): for the test's stand-ins of
    what runs on its own hardware in a real cell (the world judging the picks), so that on
    this machine's two shared cores they do not take the CPU from the stack under test.
    """

    def __init__(self, argv: Sequence[str], name: str, nice: int = 0) -> None:
        self.name = name
        self.argv = list(argv)
        self._lines: list[str] = []
        self._cond = threading.Condition()
        self.proc = subprocess.Popen(
            self.argv,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
            preexec_fn=lambda: (_die_with_parent(), os.nice(nice)),
            env=os.environ.copy(),
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self._cond:
                self._lines.append(line.rstrip("\n"))
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    @property
    def output(self) -> str:
        """Everything the process printed so far (stdout and stderr)."""
        with self._cond:
            return "\n".join(self._lines)

    def wait_for_output(self, pattern: str, timeout: float = 20.0) -> re.Match[str]:
        """Block until a line matches ``pattern``; raise with the output on exit or timeout."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        seen = 0
        with self._cond:
            while True:
                for line in self._lines[seen:]:
                    match = regex.search(line)
                    if match:
                        return match
                seen = len(self._lines)
                if self.proc.poll() is not None and not self._reader.is_alive():
                    raise RuntimeError(
                        f"{self.name} exited with code {self.proc.returncode} before printing "
                        f"/{pattern}/; output:\n{self.output}"
                    )
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise TimeoutError(
                        f"{self.name} did not print /{pattern}/ within {timeout} s; output:\n"
                        f"{self.output}"
                    )
                self._cond.wait(min(remaining, 0.2))

    def stop(self, timeout: float = 10.0) -> int:
        """Stop the process group: SIGINT (what Ctrl-C sends), then SIGTERM, then SIGKILL."""
        if self.proc.poll() is None:
            for sig, wait in (
                (signal.SIGINT, timeout),
                (signal.SIGTERM, 3.0),
                (signal.SIGKILL, 3.0),
            ):
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, sig)
                try:
                    self.proc.wait(wait)
                    break
                except subprocess.TimeoutExpired:
                    continue
        # A child that spawned its own children in the same group: make sure none survive.
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        self._reader.join(2.0)
        if self.proc.stdout is not None and not self._reader.is_alive():
            self.proc.stdout.close()
        return self.proc.returncode


def ros_argv(
    program: str | Path,
    *,
    params_file: str | Path | None = None,
    params: dict[str, object] | None = None,
    remaps: dict[str, str] | None = None,
    args: Sequence[str] = (),
) -> list[str]:
    """Build the command line a user would type: program, its args, then ``--ros-args ...``.

    ``program`` is an installed executable name (``driver``), or a path to a Python script.
    """
    path = Path(program)
    if path.suffix == ".py":
        argv = [sys.executable, str(path)]
    else:
        argv = [str(installed_executable(str(program)))]
    argv += list(args)
    ros: list[str] = []
    if params_file is not None:
        ros += ["--params-file", str(params_file)]
    for key, value in (params or {}).items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        ros += ["-p", f"{key}:={text}"]
    for src, dst in (remaps or {}).items():
        ros += ["-r", f"{src}:={dst}"]
    if ros:
        argv += ["--ros-args", *ros]
    return argv


@contextlib.contextmanager
def spinning(*nodes: object) -> Iterator[object]:
    """Spin ``nodes`` in a SingleThreadedExecutor on a background thread for the ``with`` block.

    Not the MultiThreadedExecutor: with a node's default (mutually exclusive) callback group,
    a topic that is ready while another callback runs cannot be dispatched and rclpy 7.1.6's
    MultiThreadedExecutor spins on it, starving this process (observer lag of 0.2-0.5 s under
    load: joint states, frames and results seen late; the planner node had the same defect).
    Tests block in their own thread, never in a callback, so one executor thread suffices.
    """
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor()
    for node in nodes:
        executor.add_node(node)  # type: ignore[arg-type]
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        yield executor
    finally:
        executor.shutdown(timeout_sec=2.0)
        thread.join(2.0)
        for node in nodes:
            executor.remove_node(node)  # type: ignore[arg-type]


def wait_until(
    predicate: Callable[[], bool], timeout: float, what: str, poll: float = 0.01
) -> None:
    """Poll ``predicate`` until true; raise ``TimeoutError`` naming ``what`` on timeout."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(poll)


def set_parameter(node, target: str, name: str, value: object, timeout: float = 10.0):
    """``target``'s set_parameters service with one value (bool, float, int or str, typed as
    given); returns the SetParametersResult (``successful``, ``reason``)."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    pv = ParameterValue()
    if isinstance(value, bool):
        pv.type, pv.bool_value = ParameterType.PARAMETER_BOOL, value
    elif isinstance(value, float):
        pv.type, pv.double_value = ParameterType.PARAMETER_DOUBLE, value
    elif isinstance(value, int):
        pv.type, pv.integer_value = ParameterType.PARAMETER_INTEGER, value
    else:
        pv.type, pv.string_value = ParameterType.PARAMETER_STRING, str(value)
    cli = node.create_client(SetParameters, f"{target}/set_parameters")
    assert cli.wait_for_service(timeout_sec=timeout)
    fut = cli.call_async(SetParameters.Request(parameters=[Parameter(name=name, value=pv)]))
    wait_until(fut.done, timeout, f"{target} set_parameters {name}")
    return fut.result().results[0]
