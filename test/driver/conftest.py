"""Fixtures for driver/state tests: real processes started with --ros-args --params-file."""

from __future__ import annotations

import pytest
from driver_helpers import DriverClient, params_file
from rosutil import spinning

from par4_driver.model.config import load_robot_config
from par4_driver.model.dynamics import Dynamics


@pytest.fixture(scope="session")
def dyn() -> Dynamics:
    return Dynamics(load_robot_config())


@pytest.fixture
def driver(ros_process, ros_node, tmp_path):
    """Start driver + state processes and a spinning client node; yields a factory."""
    made = []

    def start(
        driver_params: dict | None = None, hardware: dict | None = None, with_state: bool = True
    ) -> DriverClient:
        pf = params_file(tmp_path, driver_params, hardware)
        proc = ros_process("driver", params_file=pf, ready=r"active: control loop running")
        if with_state:
            ros_process("state", params_file=pf, ready=r"state node ready")
        node = ros_node("driver_test")
        client = DriverClient(node)
        client.process = proc  # the driver's output, for tests of what it logs
        ctx = spinning(node)
        ctx.__enter__()
        made.append(ctx)
        client.wait_ready(poses=with_state)
        return client

    yield start
    for ctx in made:  # the processes are stopped by ros_process's finaliser
        ctx.__exit__(None, None, None)
