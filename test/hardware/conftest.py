"""Fixtures of the hardware-layer unit tests: the default robot (no ROS)."""

from __future__ import annotations

import pytest

from par4_driver.model.config import RobotConfig, load_robot_config


@pytest.fixture(scope="session")
def config() -> RobotConfig:
    return load_robot_config()
