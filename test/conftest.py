"""Suite-wide fixtures: a real rclpy on an isolated DDS domain, subprocess nodes, executor threads.

The suite refuses to run without ROS: if rclpy or par4_msgs cannot be imported, collection fails
with the reason (no test is ever skipped for lack of ROS).
"""

from __future__ import annotations

import itertools
import sys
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


def pytest_report_header(config: pytest.Config) -> str:
    """Show which DDS domain this run uses (for debugging cross-talk)."""
    return (
        f"par4: ROS_DOMAIN_ID={DOMAIN_ID}, discovery range LOCALHOST, rclpy from {rclpy.__file__}"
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
    on the program's output that marks it ready (waited for, not slept on).
    """
    started: list[RosProcess] = []

    def start(
        program: str | Path, *, ready: str | None = None, timeout: float = 30.0, **kwargs: object
    ) -> RosProcess:
        proc = RosProcess(ros_argv(program, **kwargs), name=str(program))  # type: ignore[arg-type]
        started.append(proc)
        if ready is not None:
            proc.wait_for_output(ready, timeout)
        return proc

    yield start
    for proc in reversed(started):
        code = proc.stop()
        # pytest shows captured output only for failing tests: this is the process's side of it
        print(f"----- {proc.name} (exit {code}) -----\n{proc.output}")
