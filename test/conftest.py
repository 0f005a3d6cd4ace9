"""Suite-wide fixtures: a real rclpy on an isolated DDS domain, subprocess nodes, executor threads.

The suite refuses to run without ROS: if rclpy or par4_msgs cannot be imported, collection fails
with the reason (no test is ever skipped for lack of ROS).
"""

from __future__ import annotations

import itertools
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from rosutil import RosProcess, isolate_dds, ros_argv, spinning

DOMAIN_ID = isolate_dds()

try:
    import rclpy

    import par4_msgs.msg  # noqa: F401
except ImportError as err:  # pragma: no cover - the point is to fail loudly
    raise pytest.UsageError(
        f"the par4 test suite needs the built ROS 2 workspace ({err}); run it with 'make test'"
    ) from err

_names = itertools.count()


def host_cpu_share(seconds: float = 0.5) -> float:
    """The share of one core a busy thread gets here: its CPU time over the wall time of a pure
    Python loop. The stack tests run six Python processes at 100-1000 Hz on this VM's two
    vCPUs, and the VM's host takes a varying part of them without any steal showing in
    /proc/stat (0.85 s of CPU took 1.06-1.21 s, another hour 0.36 s took 0.5-0.7 s, idle).
    Printed at the start and the end of the run: a stack test that failed on a run whose share
    was low was short of CPU."""
    wall0, cpu0 = time.monotonic(), time.thread_time()
    while time.monotonic() - wall0 < seconds:
        sum(range(1000))
    return (time.thread_time() - cpu0) / (time.monotonic() - wall0)


_shares: list[float] = []


def pytest_sessionstart(session: pytest.Session) -> None:
    _shares.append(host_cpu_share())


def pytest_report_header(config: pytest.Config) -> str:
    """Show which DDS domain this run uses (for debugging cross-talk)."""
    return (
        f"par4: ROS_DOMAIN_ID={DOMAIN_ID}, discovery range LOCALHOST, rclpy from {rclpy.__file__}"
    )


def pytest_terminal_summary(terminalreporter, exitstatus: int, config: pytest.Config) -> None:
    """The host's CPU share at the end of the run beside the one at its start."""
    start = f"{_shares[0]:.2f}" if _shares else "?"
    end = host_cpu_share()
    terminalreporter.write_line(
        f"par4: host CPU share of one core: {start} at the start, {end:.2f} at the end"
    )


@pytest.fixture(scope="session")
def rclpy_context() -> Iterator[None]:
    """Initialise rclpy once for the test process."""
    rclpy.init()
    yield
    rclpy.try_shutdown()


@pytest.fixture
def ros_node(rclpy_context: None) -> Iterator[Callable[..., object]]:
    """Create test nodes (unique names) that are destroyed after the test."""
    created = []

    def make(prefix: str = "test") -> object:
        node = rclpy.create_node(f"{prefix}_{next(_names)}")
        created.append(node)
        return node

    yield make
    for node in created:
        node.destroy_node()


@pytest.fixture
def spin() -> Callable[..., object]:
    """Context manager that spins nodes in an executor thread: ``with spin(node): ...``."""
    return spinning


@pytest.fixture
def ros_process() -> Iterator[Callable[..., RosProcess]]:
    """Start ROS programs as a user would and always stop them, even when the test fails.

    Usage: ``proc = ros_process("driver", params_file=..., ready=r"ready")``. ``ready`` is a regex
    on the program's output that marks it ready (waited for, not slept on); ``nice`` lowers its
    CPU priority (``RosProcess``).
    """
    started: list[RosProcess] = []

    def start(
        program: str | Path,
        *,
        ready: str | None = None,
        timeout: float = 30.0,
        nice: int = 0,
        **kwargs: object,
    ) -> RosProcess:
        argv = ros_argv(program, **kwargs)  # type: ignore[arg-type]
        proc = RosProcess(argv, name=str(program), nice=nice)
        started.append(proc)
        if ready is not None:
            proc.wait_for_output(ready, timeout)
        return proc

    yield start
    for proc in reversed(started):
        code = proc.stop()
        # pytest shows captured output only for failing tests: this is the process's side of it
        print(f"----- {proc.name} (exit {code}) -----\n{proc.output}")
