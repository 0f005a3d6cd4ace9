"""Fixtures of the control-layer unit tests: the default robot and its dynamics (no ROS)."""

from __future__ import annotations

import pytest

from par4_driver.model.config import RobotConfig, load_robot_config
from par4_driver.model.dynamics import Dynamics


@pytest.fixture(scope="session")
def config() -> RobotConfig:
    return load_robot_config()


@pytest.fixture(scope="session")
def dyn(config: RobotConfig) -> Dynamics:
    return Dynamics(config)
